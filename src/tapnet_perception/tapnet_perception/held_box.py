"""Re-measuring a box held by the suction gripper, so that its hidden extent is known before packing.

Set-up: after the pick, the robot holds the box in front of a camera that sees the face *opposite* the
gripped one: a camera looking up at the box from below (a bottom-up view), or the source camera when the
box was picked from the side. The gripped face lies in the plane through the cup tip perpendicular to
the grasp axis, so the cup tip pose fixes one side of the box exactly and the camera the other:

* the points in front of the tip (``0 < s < max_extent_m`` along the grasp axis, within
  ``max_extent_m`` of it sideways) are the box (the gripper is behind the tip);
* the far face is the plane fitted to those points near the largest ``s`` (``far_face``); the gripped
  face is parallel to it through the tip, so the tip's distance to it is the box's extent across the
  two faces;
* the far face's minimum-area rectangle in its plane gives the two other extents and the box's rotation.

The far face is fitted rather than taken perpendicular to the grasp axis because a cup put on a face
whose perceived normal was a few degrees off holds the box tilted by that much: a box 0.2 m deep
tilted 5 degrees spans 17 mm along the axis across its far face, and a band of a few millimetres
perpendicular to the axis held only a strip of it (a 0.18 m face measured 0.13 m, the depth 35 mm
short, for boxes grasped on the narrow visible part of a partly covered top).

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
    """Points within this of the far face's plane belong to it."""
    max_tilt_deg: float = 20.0
    """The held box's far face may tilt this much from perpendicular to the grasp axis: the candidates for
    it are the points within the depth that tilt spans across ``max_extent_m`` of the farthest level."""
    edge_correction_px: float = 0.5
    """Added to each side measured in the far face, in pixels at the face's distance: the outline of the
    face's pixel centres falls about this short of its edges in the simulated camera, for a box that hangs
    a degree or so off the tip's axis, as one held by a cup put on a perceived face does (40 such boxes:
    sides 0.8 mm long with a whole pixel added, 0.6 mm short with none, 0.1 mm long with half; held
    exactly square to the camera they come out 1.3 mm short with half). A side 0.5 mm over a whole
    grid unit is planned a unit larger, so a bias of a millimetre made most measured boxes a unit larger
    on both sides. Calibrate it for a real sensor."""
    plane_trials: int = 64
    """Random three-point planes tried for the far face (seeded: the same frame gives the same result)."""
    min_face_points: int = 50
    """Fewer far-face points than this is no measurement."""


@dataclass(frozen=True)
class HeldBoxMeasurement:
    """A held box measured from one frame."""

    status: str
    """'ok', 'not_seen' (too few points in front of the tip) or 'bad_input: <why>'."""
    size: np.ndarray | None
    """(3,) extents (m) along the box frame's X, Y (in the far face) and Z (across it: the grasp axis, or
    within ``HeldBoxConfig.max_tilt_deg`` of it)."""
    world_T_box: np.ndarray | None
    """(4, 4) box centre pose; its Z axis is the far face's normal, away from the tip."""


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
    fitted = far_face(box, config)
    if fitted is None:
        return HeldBoxMeasurement(status="not_seen", size=None, world_T_box=None)
    normal, depth_along, face = fitted
    u = np.array([1.0, 0.0, 0.0]) - normal[0] * normal  # the tip's x in the face's plane
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    (cu, cv), (a, b), angle = cv2.minAreaRect(np.column_stack([face @ u, face @ v]).astype(np.float32))
    theta = np.radians(angle)
    x_axis = np.cos(theta) * u + np.sin(theta) * v
    extents = [a, b]
    if b > a:  # X along the longer side, as source perception does
        x_axis, extents = -np.sin(theta) * u + np.cos(theta) * v, [b, a]
    tip_T_box = np.eye(4)
    tip_T_box[:3, :3] = np.column_stack([x_axis, np.cross(normal, x_axis), normal])
    tip_T_box[:3, 3] = cu * u + cv * v + normal * depth_along / 2
    pixel = float(np.linalg.norm(face.mean(axis=0) - tip_T_camera[:3, 3])) / frame.K[0, 0]
    edge = config.edge_correction_px * pixel
    size = np.array([extents[0] + edge, extents[1] + edge, depth_along])
    return HeldBoxMeasurement(status="ok", size=size, world_T_box=world_T_tip @ tip_T_box)


def far_face(box: np.ndarray, config: HeldBoxConfig) -> tuple[np.ndarray, float, np.ndarray] | None:
    """``(normal (3,), distance, points (m, 3))`` of the held box's far face among ``box`` (n, 3) points in
    the tip frame, or None when too few points make one: the plane through three of the candidates (the
    points near the farthest level along the grasp axis) that the most candidates lie on, refitted to
    them. Its normal points away from the tip; ``distance`` is the tip's distance to the plane."""
    far = np.quantile(box[:, 2], 0.99)
    span = config.max_extent_m * np.tan(np.radians(config.max_tilt_deg))
    candidates = box[box[:, 2] > far - span - config.far_face_tolerance_m]
    if len(candidates) < config.min_face_points:
        return None
    rng = np.random.default_rng(0)
    best, best_count = None, 0
    for _ in range(config.plane_trials):
        a, b, c = candidates[rng.choice(len(candidates), 3, replace=False)]
        normal = np.cross(b - a, c - a)
        if np.linalg.norm(normal) < 1e-9:
            continue
        normal /= np.linalg.norm(normal) * np.sign(normal[2] or 1.0)
        if normal[2] < np.cos(np.radians(config.max_tilt_deg)):
            continue
        count = int(np.sum(np.abs((candidates - a) @ normal) < config.far_face_tolerance_m))
        if count > best_count:
            best, best_count = (normal, float(a @ normal)), count
    if best is None:
        return None
    normal, distance = best
    face = candidates[np.abs(candidates @ normal - distance) < config.far_face_tolerance_m]
    if len(face) < config.min_face_points:
        return None
    centre = face.mean(axis=0)
    normal = np.linalg.svd(face - centre, full_matrices=False)[2][2]
    normal *= np.sign(normal[2] or 1.0)
    face = candidates[np.abs((candidates - centre) @ normal) < config.far_face_tolerance_m]
    return normal, float(np.median(face @ normal)), face
