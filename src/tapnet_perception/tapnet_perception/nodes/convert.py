"""Messages of the cell to and from the core's types: poses, images, detected boxes, precedence, QoS.

Shared by every node package that may import ``tapnet_perception`` (perception, policy, sim). Poses are
4x4 homogeneous matrices in metres (``world_T_box``: box frame to world); images are numpy arrays.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Pose
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import CameraInfo, Image
from tapnet_interfaces.msg import DetectedBox, PrecedenceEdge

from ..precedence import AB_KINDS, Edge, Precedence

LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Latched topics (scene, container state, cell state, ground truth): a late subscriber gets the last one."""
EVENTS = QoSProfile(depth=50, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Event topics (the chosen picks): each message counts, so the writer keeps the recent ones until every
reader has them (a history of one lets a quick second pick replace the first before a loaded recorder
takes it), and a late subscriber gets those recent ones."""
SENSOR = qos_profile_sensor_data
"""Camera images and camera info: best effort, shallow history."""
RELIABLE_SENSOR = QoSProfile(depth=5, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
"""Camera topics where frames must not be lost (the simulated cell: megabyte frames over best-effort DDS
lose fragments under load, and each capture is one frame the cell waits for)."""
EDGE_KINDS = {"MB": PrecedenceEdge.MB, "XAB": PrecedenceEdge.XAB, "YAB": PrecedenceEdge.YAB,
              "ZAB": PrecedenceEdge.ZAB}


def image_qos(name: str) -> QoSProfile:
    """The camera QoS a node's ``image_qos`` parameter names: 'sensor' (sensor-data) or 'reliable'."""
    if name not in ("sensor", "reliable"):
        raise ValueError(f"image_qos must be 'sensor' or 'reliable', got {name!r}")
    return SENSOR if name == "sensor" else RELIABLE_SENSOR


def pose_to_matrix(pose: Pose) -> np.ndarray:
    """geometry_msgs/Pose to a (4, 4) transform."""
    q = pose.orientation
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    T[:3, 3] = (pose.position.x, pose.position.y, pose.position.z)
    return T


def matrix_to_pose(T: np.ndarray) -> Pose:
    """A (4, 4) rigid transform to geometry_msgs/Pose."""
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in T[:3, 3])
    q = Rotation.from_matrix(np.asarray(T)[:3, :3]).as_quat()
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (float(v) for v in q)
    return pose


def vector(msg) -> np.ndarray:
    """geometry_msgs/Vector3 (or Point) to (3,) float."""
    return np.array([msg.x, msg.y, msg.z], dtype=float)


def set_vector(msg, values) -> None:
    """Write (3,) values into a Vector3 or Point in place."""
    msg.x, msg.y, msg.z = (float(v) for v in values)


def detected_box(box_id: int, size_m, world_T_box, uncertain=(False, False, False), confidence=1.0) -> DetectedBox:
    """A DetectedBox message of one box: size (3,) m along its local axes, pose (4, 4)."""
    box = DetectedBox(id=int(box_id), uncertain=[bool(u) for u in uncertain], confidence=float(confidence))
    set_vector(box.size, size_m)
    box.pose = matrix_to_pose(world_T_box)
    return box


def box_arrays(boxes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """DetectedBox messages to ids (n,), sizes (n, 3) m and poses (n, 4, 4)."""
    ids = np.array([b.id for b in boxes], dtype=np.int64)
    sizes = np.array([vector(b.size) for b in boxes], dtype=float).reshape(-1, 3)
    poses = np.array([pose_to_matrix(b.pose) for b in boxes], dtype=float).reshape(-1, 4, 4)
    return ids, sizes, poses


def edges_to_msgs(edge_list: list[Edge], ids) -> list[PrecedenceEdge]:
    """Core edges (indices into ``ids``; side 0/1, None for MB) to messages (box ids; side -1/+1, 0 for MB)."""
    return [PrecedenceEdge(kind=EDGE_KINDS[e.kind], src=int(ids[e.src]), dst=int(ids[e.dst]),
                           side=0 if e.side is None else 2 * e.side - 1) for e in edge_list]


def precedence_from_msgs(edge_msgs, ids) -> Precedence:
    """The ``Precedence`` over boxes ``ids`` (n,) that the edge messages describe (unknown ids: ``ValueError``)."""
    index = {int(box_id): i for i, box_id in enumerate(ids)}
    n = len(ids)
    mb, ab = np.zeros((n, n), bool), np.zeros((n, 3, 2, n), bool)
    for e in edge_msgs:
        if e.src not in index or e.dst not in index:
            raise ValueError(f"precedence edge {e.src} -> {e.dst} names a box that is not in the scene")
        src, dst = index[e.src], index[e.dst]
        if e.kind == PrecedenceEdge.MB:
            mb[dst, src] = True
        elif e.kind in (PrecedenceEdge.XAB, PrecedenceEdge.YAB, PrecedenceEdge.ZAB) and e.side in (-1, 1):
            ab[dst, e.kind - 1, (e.side + 1) // 2, src] = True
        else:
            raise ValueError(f"precedence edge {e.src} -> {e.dst}: kind {e.kind} side {e.side} is not valid")
    return Precedence(mb=mb, ab=ab)


def image_to_array(msg: Image) -> np.ndarray:
    """sensor_msgs/Image (rgb8 or 32FC1) to (H, W, 3) uint8 or (H, W) float32."""
    if msg.encoding == "rgb8":
        return np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.width, 3)
    if msg.encoding == "32FC1":
        return np.frombuffer(bytes(msg.data), np.float32).reshape(msg.height, msg.width)
    raise ValueError(f"image encoding {msg.encoding!r} is not rgb8 or 32FC1")


def array_to_image(array: np.ndarray, header) -> Image:
    """(H, W, 3) uint8 to rgb8 or (H, W) float32 metres to 32FC1."""
    array = np.ascontiguousarray(array)
    rgb = array.ndim == 3
    data = array.astype(np.uint8 if rgb else np.float32)
    return Image(header=header, height=array.shape[0], width=array.shape[1],
                 encoding="rgb8" if rgb else "32FC1", is_bigendian=0,
                 step=array.shape[1] * (3 if rgb else 4), data=data.tobytes())


def camera_info(K: np.ndarray, width: int, height: int, header) -> CameraInfo:
    """CameraInfo of an undistorted pinhole camera with intrinsics (3, 3) K."""
    K = np.asarray(K, float)
    P = np.hstack([K, np.zeros((3, 1))])
    return CameraInfo(header=header, width=int(width), height=int(height), distortion_model="plumb_bob",
                      d=[0.0] * 5, k=K.flatten().tolist(), r=np.eye(3).flatten().tolist(), p=P.flatten().tolist())


def stamp_ns(stamp) -> int:
    """builtin_interfaces/Time to integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


__all__ = ["AB_KINDS", "LATCHED", "SENSOR", "array_to_image", "image_qos", "box_arrays", "camera_info", "detected_box",
           "edges_to_msgs", "image_to_array", "matrix_to_pose", "pose_to_matrix", "precedence_from_msgs",
           "set_vector", "stamp_ns", "vector"]
