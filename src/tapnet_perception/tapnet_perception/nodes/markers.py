"""visualization_msgs/MarkerArray of boxes: the source scene, the container contents, the chosen pick."""
from __future__ import annotations

from visualization_msgs.msg import Marker, MarkerArray

from .convert import matrix_to_pose, set_vector

PALETTE = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16), (0.58, 0.4, 0.74),
           (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5), (0.74, 0.74, 0.13), (0.09, 0.75, 0.81)]


def box_markers(header, namespace: str, boxes, alpha: float = 0.8) -> MarkerArray:
    """One CUBE marker per ``(id, size (3,) m, world_T_box (4, 4))``, after a DELETEALL of the namespace."""
    clear = Marker(header=header, ns=namespace, action=Marker.DELETEALL)
    out = [clear]
    for box_id, size, world_T_box in boxes:
        marker = Marker(header=header, ns=namespace, id=int(box_id), type=Marker.CUBE, action=Marker.ADD)
        marker.pose = matrix_to_pose(world_T_box)
        set_vector(marker.scale, size)
        r, g, b = PALETTE[int(box_id) % len(PALETTE)]
        marker.color.r, marker.color.g, marker.color.b, marker.color.a = r, g, b, alpha
        out.append(marker)
    return MarkerArray(markers=out)
