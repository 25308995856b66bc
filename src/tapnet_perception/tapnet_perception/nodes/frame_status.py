"""What the perception nodes made of each camera frame, on the standard ``/diagnostics`` topic.

A frame perception refuses (bad input: NaN or zero depth, images that disagree, intrinsics of another
resolution) yields no scene and no height map: the last good one stays latched, and publishing an
empty scene instead would tell the cell the source is empty. So the refusal has to be said somewhere
else, and ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``) is where ROS tools (rqt_robot_monitor,
Foxglove) and an integrator's monitoring look for a sensor's health. One status per frame: level OK for
a clean frame (an empty source area included), WARN for one used with a caveat (boxes cut by the image
border, container cells out of view), ERROR for one refused; its ``frame_stamp_ns`` value names the
frame, so the cell can stop waiting for a result that will not come and capture again.
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from .convert import stamp_ns

TOPIC = "/diagnostics"
CAMERAS = {"source": "source_camera", "container": "container_camera"}
"""Which camera each perception node reports on, by the cell's name for its output."""
CLEAN = ("ok", "no_boxes")
"""Perception statuses of frames used without a caveat: the source area is empty at every episode's end."""


def status_name(camera: str) -> str:
    """The DiagnosticStatus name of the perception of ``camera`` (a value of :data:`CAMERAS`)."""
    return f"tapnet_perception: {camera}"


def frame_status(camera: str, header, status: str, used: bool, **values) -> DiagnosticArray:
    """The diagnostics of one frame of ``camera`` (its image ``header``): perception's ``status`` string,
    whether its result was ``used`` (published), and any further ``values``."""
    level = DiagnosticStatus.ERROR if not used else DiagnosticStatus.OK if status in CLEAN else DiagnosticStatus.WARN
    message = status if used else f"frame refused: {status}"
    pairs = {"frame_stamp_ns": stamp_ns(header.stamp), "status": status, **values}
    entry = DiagnosticStatus(level=level, name=status_name(camera), message=message, hardware_id=camera,
                             values=[KeyValue(key=k, value=str(v)) for k, v in pairs.items()])
    return DiagnosticArray(header=header, status=[entry])


def refused_frames(array: DiagnosticArray, camera: str) -> list[tuple[int, str]]:
    """``(frame stamp ns, message)`` of each frame of ``camera`` that ``array`` reports refused."""
    out = []
    for entry in array.status:
        if entry.name != status_name(camera) or entry.level != DiagnosticStatus.ERROR:
            continue
        stamp = next((kv.value for kv in entry.values if kv.key == "frame_stamp_ns"), None)
        if stamp is not None and stamp.isdigit():
            out.append((int(stamp), entry.message))
    return out
