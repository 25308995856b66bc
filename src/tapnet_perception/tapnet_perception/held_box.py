"""Re-measuring a box held by the suction gripper, so that its hidden extent is known before packing.

Set-up: after the pick, the robot holds the box in front of a camera that sees the face *opposite* the
gripped one: a camera looking up at the box from below (a bottom-up view), or the source camera when the
box was picked from the side. The gripped face lies in the plane through the cup tip perpendicular to
the grasp axis, so the cup tip pose fixes one side of the box exactly and the camera the other:

* the points in front of the tip (``0 < s < max_extent_m`` along the grasp axis, within
  ``max_extent_m`` of it sideways) are the box (the gripper is behind the tip);
* the far face is the set of those points near the largest ``s``; ``s`` there is the box's extent
  along the grasp axis;
* the far face's minimum-area rectangle in the plane perpendicular to the axis gives the two other
  extents and the box's rotation about the axis.

Frames: ``world_T_tip`` has its z axis along the grasp direction, pointing from the cup into the box.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .point_cloud import backproject
from .rgbd import BadInput, RgbdFrame, checked


@dataclass(frozen=True)
class HeldBoxConfig:
    """Limits of the held-box measurement (m)."""

    max_extent_m: float = 0.5
    """Points farther than this from the tip, along or across the grasp axis, are not the box."""
    far_face_tolerance_m: float = 0.004
    """Points within this of the farthest level along the axis make up the far face."""
    min_face_points: int = 50
    """Fewer far-face points than this is no measurement."""


@dataclass(frozen=True)
class HeldBoxMeasurement:
    """A held box measured from one frame."""

    status: str
    """'ok', 'not_seen' (too few points in front of the tip) or 'bad_input: <why>'."""
    size: np.ndarray | None
    """(3,) extents (m) along the box frame's X, Y (across the grasp axis) and Z (along it)."""
    world_T_box: np.ndarray | None
    """(4, 4) box centre pose; its Z axis is the grasp axis."""


def measure_held_box(frame: RgbdFrame, world_T_tip: np.ndarray,
                     config: HeldBoxConfig = HeldBoxConfig()) -> HeldBoxMeasurement:
    """Size and pose of the box held at ``world_T_tip`` as seen in ``frame`` (see the module docstring)."""
    try:
        frame = checked(frame, min_valid_fraction=0.0)  # the box alone against empty space is normal
    except BadInput as error:
        return HeldBoxMeasurement(status=f"bad_input: {error}", size=None, world_T_box=None)
    tip_T_camera = np.linalg.inv(world_T_tip) @ frame.world_T_camera
    points = backproject(frame.depth, frame.K, tip_T_camera).reshape(-1, 3)
    points = points[np.isfinite(points[:, 2])]
    box = points[(points[:, 2] > 0) & (points[:, 2] < config.max_extent_m)
                 & (np.linalg.norm(points[:, :2], axis=1) < config.max_extent_m)]
    if len(box) < config.min_face_points:
        return HeldBoxMeasurement(status="not_seen", size=None, world_T_box=None)
    far = np.quantile(box[:, 2], 0.99)
    face = box[np.abs(box[:, 2] - far) < config.far_face_tolerance_m]
    if len(face) < config.min_face_points:
        return HeldBoxMeasurement(status="not_seen", size=None, world_T_box=None)
    depth_along = float(np.median(face[:, 2]))
    (cx, cy), (a, b), angle = cv2.minAreaRect(face[:, :2].astype(np.float32))
    theta = np.radians(angle)
    x_axis = np.array([np.cos(theta), np.sin(theta), 0.0])
    extents = [a, b]
    if b > a:  # X along the longer side, as source perception does
        x_axis, extents = np.array([-np.sin(theta), np.cos(theta), 0.0]), [b, a]
    tip_T_box = np.eye(4)
    tip_T_box[:3, :3] = np.column_stack([x_axis, np.cross([0.0, 0.0, 1.0], x_axis), [0.0, 0.0, 1.0]])
    tip_T_box[:3, 3] = [cx, cy, depth_along / 2]
    # The outline of pixel centres falls half a pixel short of each edge: add one pixel's footprint.
    pixel = float(np.linalg.norm(face.mean(axis=0) - tip_T_camera[:3, 3])) / frame.K[0, 0]
    size = np.array([extents[0] + pixel, extents[1] + pixel, depth_along])
    return HeldBoxMeasurement(status="ok", size=size, world_T_box=world_T_tip @ tip_T_box)
