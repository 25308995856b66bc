"""Suction grasps for a packing state, and the box and tool poses that state asks for at place.

Packing state ``s = 2 a + r`` (paper sec. 3.1, same convention as ``tapnet_perception.boxes``): the box's
local axis ``a`` (0 = X, 1 = Y, 2 = Z) ends up vertical in the container and is the axis the suction cup
grasps along, from the face on side ``side`` (+1 or -1 along that axis); ``r`` turns the box 90 degrees
about it. In the container frame, x holds local axis ``u`` and y local axis ``v``, where ``(u, v)`` are
the two other axes in increasing order, swapped when ``r == 1``.

Frames, all 4x4 homogeneous in metres: ``world_T_box`` at the box centre with its local axes;
``world_T_tool`` is the TCP (suction cup contact) with its z-axis pointing into the grasped face and its
x-axis along local axis ``u``; ``tool_T_box`` is fixed from pick to release. Sizes are enlarged by
``size_margin_m`` before anything else, so the held box clears walls by half the margin and is released
half the margin above its support rather than pushed into it; the cup's compliance takes up the same half
margin at pick.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GraspConfig:
    """How boxes are grasped and released."""

    size_margin_m: float = 0.004
    """Added to every detected extent (in total, half on each side) before planning, metres."""
    min_face_normal_z: float = -0.05
    """Smallest world-z component of the grasped face's outward normal; below it the cup would come from
    underneath the box (through the table), so the grasp is refused."""
    cup_diameter_m: float = 0.03
    """Suction cup diameter: the grasped face must be at least this wide along both of its edges, metres."""
    release_clearance_m: float = 0.002
    """The placed box's bottom is released this high above its slot's floor, metres."""


@dataclass(frozen=True)
class Grasp:
    """A planned suction grasp of one box, fixed from pick to release."""

    world_T_tool: np.ndarray
    """TCP pose at pick (4x4): on the grasped face's centre, z-axis into the face."""
    tool_T_box: np.ndarray
    """The held box in the TCP frame (4x4); a signed permutation plus an offset along tool z."""
    size_m: np.ndarray
    """``(3,)`` enlarged box size along its local axes, metres."""
    state: int
    """Packing state ``2 a + r``."""
    side: int
    """Which face along axis ``a`` is grasped: +1 or -1."""


@dataclass(frozen=True)
class GraspFailure:
    """Why a box cannot be grasped in the asked state."""

    reason: str


def container_axes(state: int) -> tuple[int, int, int]:
    """The box's local axes lying along the container's x, y and z in packing state ``state``."""
    a, r = divmod(state, 2)
    u, v = (i for i in range(3) if i != a)
    return (v, u, a) if r else (u, v, a)


def plan_grasp(world_T_box: np.ndarray, size_m, state: int, side: int,
               config: GraspConfig = GraspConfig()) -> Grasp | GraspFailure:
    """The suction grasp that packs the box in ``state``, or why none exists.

    ``world_T_box`` (4x4) is the detected box pose, ``size_m`` its ``(3,)`` detected local extents.
    """
    if state not in range(6) or side not in (1, -1):
        raise ValueError(f"state must be in 0..5 and side +-1, got {state}, {side}")
    size = np.asarray(size_m, dtype=float) + config.size_margin_m
    u, v, a = container_axes(state)
    world_R_box = world_T_box[:3, :3]
    normal = side * world_R_box[:, a]
    if normal[2] < config.min_face_normal_z:
        return GraspFailure(f"grasped face (axis {a}, side {side:+d}) faces down (normal z {normal[2]:.2f}): "
                            "the tool would approach from below the table")
    if min(size[u], size[v]) < config.cup_diameter_m:
        return GraspFailure(f"grasped face {size[u]:.3f} x {size[v]:.3f} m is narrower than the suction cup")
    world_R_tool = np.column_stack([world_R_box[:, u], np.cross(-normal, world_R_box[:, u]), -normal])
    world_T_tool = np.eye(4)
    world_T_tool[:3, :3] = world_R_tool
    world_T_tool[:3, 3] = world_T_box[:3, 3] + normal * size[a] / 2.0
    tool_T_box = np.linalg.inv(world_T_tool) @ world_T_box
    return Grasp(world_T_tool, tool_T_box, size, state, side)


def placed_box_poses(grasp: Grasp, world_T_container: np.ndarray, min_corner_m, extent_m,
                     config: GraspConfig = GraspConfig()) -> tuple[np.ndarray, np.ndarray]:
    """The two ``world_T_box_placed`` (4x4) that put the box in its slot, grasped face up.

    ``min_corner_m`` (3,) is the slot's minimum corner and ``extent_m`` (3,) its oriented extent, both in
    the container frame. The box is centred in the slot's footprint and rests on its floor. A box is
    symmetric under a half turn about the vertical, so both half turns fill the same slot; they differ
    by 180 degrees in the last wrist joint, which the planner uses to shorten the move.
    """
    u, v, a = container_axes(grasp.state)
    corner, extent = np.asarray(min_corner_m, dtype=float), np.asarray(extent_m, dtype=float)
    container_p_box = np.array([corner[0] + extent[0] / 2.0, corner[1] + extent[1] / 2.0,
                                corner[2] + grasp.size_m[a] / 2.0 + config.release_clearance_m])
    poses = []
    for flip in (1.0, -1.0):
        container_R_box = np.zeros((3, 3))
        container_R_box[:, a] = [0.0, 0.0, grasp.side]
        container_R_box[:, u] = [flip, 0.0, 0.0]
        container_R_box[:, v] = [0.0, 1.0, 0.0]
        container_R_box[:, v] *= np.linalg.det(container_R_box)  # the sign of y that keeps it a rotation
        container_T_box = np.eye(4)
        container_T_box[:3, :3], container_T_box[:3, 3] = container_R_box, container_p_box
        poses.append(world_T_container @ container_T_box)
    return poses[0], poses[1]


def place_tool_pose(grasp: Grasp, world_T_box_placed: np.ndarray) -> np.ndarray:
    """TCP pose ``world_T_tool`` (4x4) that holds the grasped box at ``world_T_box_placed``."""
    return world_T_box_placed @ np.linalg.inv(grasp.tool_T_box)
