"""From a perceived scene and the cell's placements to a packing decision, and back to metres.

No ROS here: the policy node converts messages to these arrays. Frames and units: the scene is in the world
frame (metres, ``world_T_box`` (4, 4) per box); the container grid frame has its origin at the inner floor's
min corner and the world's axes (``world_T_container``), in grid units of ``metres_per_unit`` metres.
Packing state ``s = 2 a + r`` as in ``tapnet_perception.boxes``: local axis ``a`` ends up vertical and is the
grasped axis.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tapnet_perception.boxes import N_STATES, oriented_axes
from tapnet_perception.oriented_precedence import OrientedPrecedenceConfig
from tapnet_perception.precedence import Precedence

from .container import Placement
from .env import TapEnv

MIN_FACE_NORMAL_Z = -0.05
"""A face whose outward normal points lower than this cannot be grasped (the cup would come from below);
the motion planner's ``GraspConfig.min_face_normal_z``."""
HELD_STATES = (4, 5)
"""States of a held box re-measured in its grasp frame (local Z = grasp axis, held_box.py): Z vertical."""


@dataclass(frozen=True)
class Decision:
    """One chosen pick and place."""

    index: int
    """Row of the box in the scene arrays."""
    state: int
    """Packing state 0..5."""
    side: int
    """Grasped face along the state's vertical axis: +1 or -1."""
    container: int
    """Container index the box goes to."""
    corner: tuple[int, int, int]
    """Resting min corner in the container grid frame (grid units)."""
    extent: tuple[int, int, int]
    """Extent along the container axes (grid units)."""
    ems: tuple[int, ...]
    """The chosen EMS ``(cx, cy, cz, dx, dy, dz)``."""
    score: float
    """The policy's score of the pair, when it has one; else 0."""


SIZE_TOLERANCE_M = 0.0005
"""Perceived extents this close above a whole unit still round down (perception's own noise)."""


def sizes_in_units(sizes_m: np.ndarray, metres_per_unit: float, clearance_m: float = 0.0) -> np.ndarray:
    """Perceived extents (n, 3) m, each ``clearance_m`` larger, to whole grid units (n, 3) int64, rounded
    up, at least one unit.

    Rounding up keeps a box inside the space the packing core gives it: a box planned a unit too small
    would press against its neighbours in the container. The clearance is room to put it there: an arm
    lowering a box into a slot of exactly its size would scrape the walls and neighbours on the way.
    """
    units = np.ceil((np.asarray(sizes_m, float) + clearance_m - SIZE_TOLERANCE_M) / metres_per_unit)
    return np.maximum(units, 1).astype(np.int64).reshape(-1, 3)


@dataclass(frozen=True)
class SourceArea:
    """The source tray: its inner rectangle on the table and the world z of its wall tops (m)."""

    min_xy: tuple[float, float]
    max_xy: tuple[float, float]
    wall_top_z: float
    clearance_m: float = OrientedPrecedenceConfig.gripper_clearance_m
    """Room a suction cup needs in front of a face: the depth of precedence's access volumes."""

    def walled(self, world_T_boxes: np.ndarray, sizes_m: np.ndarray) -> np.ndarray:
        """``(n, 3, 2)`` bool: the face's centre is below the wall tops and the room in front of it is not
        inside the tray (the face looks into a wall a cup cannot get between)."""
        poses, half = np.asarray(world_T_boxes, float), np.asarray(sizes_m, float) / 2
        out = np.zeros((len(poses), 3, 2), bool)
        for axis in range(3):
            for side, sign in ((0, -1.0), (1, 1.0)):
                normal = poses[:, :3, axis] * sign  # (n, 3)
                centre = poses[:, :3, 3] + normal * half[:, axis:axis + 1]
                front = centre[:, :2] + normal[:, :2] * self.clearance_m
                outside = np.any((front < self.min_xy) | (front > self.max_xy), axis=1)
                out[:, axis, side] = outside & (centre[:, 2] < self.wall_top_z) & (np.abs(normal[:, 2]) < 0.5)
        return out


def graspable_faces(prec: Precedence, world_T_boxes: np.ndarray, sizes_m: np.ndarray | None = None,
                    area: SourceArea | None = None) -> np.ndarray:
    """``(n, 3, 2)`` bool: face ``side`` (0 negative, 1 positive) of local axis ``a`` of box i is free of
    blockers, does not face down (``MIN_FACE_NORMAL_Z``) and, given the source ``area`` and the boxes'
    ``sizes_m``, does not look into its walls."""
    free = ~prec.ab.any(axis=-1)  # blockers among the scene's boxes, which are all still in the source
    normal_z = np.asarray(world_T_boxes)[:, 2, :3]  # (n, 3) world z of each local axis
    upright = np.stack([-normal_z, normal_z], axis=-1) >= MIN_FACE_NORMAL_Z
    faces = free & upright
    if area is not None:
        faces &= ~area.walled(world_T_boxes, sizes_m)
    return faces


def state_filter(faces: np.ndarray, excluded: np.ndarray, held: int | None, any_grasp: bool = False) -> np.ndarray:
    """``(6 n,)`` bool states a decision may use: a graspable face on the vertical axis, that grasp axis not
    ``excluded`` (``(n, 3)`` bool: box i may not be taken along local axis a); with ``held`` only that box's:
    its ``HELD_STATES`` (it stays on the cup) unless that grasp is excluded, or with ``any_grasp`` every
    state with a graspable face and an axis not excluded (it is put back and picked again)."""
    n = len(faces)
    axis = np.arange(N_STATES) // 2
    allowed = ~np.asarray(excluded, bool)[:, axis]  # (n, 6)
    ok = faces[:, axis].any(axis=-1) & allowed
    if held is not None:
        keep = ok[held].copy() if any_grasp else np.isin(np.arange(N_STATES), HELD_STATES) & allowed[held]
        ok[:] = False
        ok[held] = keep
    return ok.reshape(n * N_STATES)


def matching_axes(world_T_a: np.ndarray, world_T_b: np.ndarray) -> np.ndarray:
    """``(3,)`` int: for each local axis of frame ``a``, the local axis of frame ``b`` most nearly parallel to
    it. Two fits of one box (perceived, re-measured held) order and sign their axes independently; an
    exclusion or a grasp named in one frame is carried into the other by this."""
    dots = np.abs(np.asarray(world_T_a)[:3, :3].T @ np.asarray(world_T_b)[:3, :3])
    return dots.argmax(axis=1)


def restore(env: TapEnv, sizes_units: np.ndarray, prec: Precedence, placements: list[list[Placement]],
            states: np.ndarray, sure: np.ndarray | None = None) -> None:
    """Rebuild ``env`` for one decision: the perceived source, the packed containers, the allowed states,
    and which boxes' sizes are sure (none of their extents a guess)."""
    env.restore(sizes_units, prec, placements, state_filter=states, sure=sure)


def decide(env: TapEnv, policy, faces: np.ndarray, world_T_boxes: np.ndarray) -> Decision | None:
    """The policy's pair on the restored ``env`` as a ``Decision``; None when no pair is valid."""
    obs = env.observation
    if not obs.valid.any():
        return None
    j, k = policy.select(env)
    index, state = divmod(int(j), N_STATES)
    axis = state // 2
    sides = [s for s in (1, 0) if faces[index, axis, s]] or [1, 0]
    # The free face that looks up most: the cup comes from above where it can.
    normal_z = np.asarray(world_T_boxes)[index, 2, axis]
    side = max(sides, key=lambda s: normal_z * (2 * s - 1))
    ems = tuple(int(v) for v in obs.ems[k])
    x, y = obs.footprint(j, k)
    corner = (int(x), int(y), int(obs.z_rest[j, k]))
    score = float(getattr(policy, "last_score", 0.0) or 0.0)
    return Decision(index, state, 2 * side - 1, int(obs.ems_container[k]), corner,
                    tuple(int(v) for v in obs.state_sizes[j]), ems, score)


def placements_by_container(records, open_container: int) -> list[list[Placement]]:
    """Placement lists for containers ``0..open_container`` from ``(container, pick, state, corner, extent)``."""
    out: list[list[Placement]] = [[] for _ in range(max(open_container, 0) + 1)]
    for container, pick, state, corner, extent in records:
        if 0 <= container < len(out):
            out[container].append(Placement(int(pick), int(state), tuple(int(v) for v in corner),
                                            tuple(int(v) for v in extent)))
    return out


def placed_box_pose(state: int, side: int, corner, extent, world_T_container: np.ndarray,
                    metres_per_unit: float) -> np.ndarray:
    """(4, 4) world_T_box of the box at rest in its slot: local axes as the state orders them, the grasped
    face (``side`` of the vertical axis) on top."""
    u, v, a = oriented_axes(state)
    rotation = np.zeros((3, 3))
    rotation[:, a] = (0.0, 0.0, float(side))
    rotation[:, u] = (1.0, 0.0, 0.0)
    rotation[:, v] = (0.0, 1.0, 0.0)
    if np.linalg.det(rotation) < 0:
        rotation[:, v] *= -1.0  # a box is symmetric: flipping one axis keeps the same cuboid
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = (np.asarray(world_T_container)[:3, :3] @ ((np.asarray(corner) + np.asarray(extent) / 2) * metres_per_unit)
                   + np.asarray(world_T_container)[:3, 3])
    return pose


def face_tool_pose(world_T_box: np.ndarray, size_m, axis: int, side: int) -> np.ndarray:
    """(4, 4) TCP pose on the centre of face ``side`` (+-1) of local ``axis``, z into the face."""
    world_T_box = np.asarray(world_T_box, float)
    normal = world_T_box[:3, axis] * side
    x = world_T_box[:3, (axis + 1) % 3]
    z = -normal
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    pose[:3, 3] = world_T_box[:3, 3] + normal * np.asarray(size_m, float)[axis] / 2
    return pose


def released(prec: Precedence, index: int) -> Precedence:
    """``prec`` with box ``index`` taken out of the source: it is held, nothing blocks it any more."""
    mb, ab = prec.mb.copy(), prec.ab.copy()
    mb[index], mb[:, index] = False, False
    ab[index], ab[..., index] = False, False
    return Precedence(mb=mb, ab=ab)


def in_measured_frame(prec: Precedence, index: int, world_T_perceived: np.ndarray,
                      world_T_measured: np.ndarray) -> Precedence:
    """``prec`` with box ``index``'s blocked faces carried from its perceived frame to its measured one.

    Re-measuring a box gives it a new frame (held_box.py: local Z along the grasp axis), so its local axes
    are those of the perceived box permuted and maybe flipped; its access edges (``ab[index]``, by local
    axis and side) must follow, or a regrasp would take a face that perception found blocked.
    """
    alignment = np.asarray(world_T_perceived)[:3, :3].T @ np.asarray(world_T_measured)[:3, :3]  # cosines
    ab = prec.ab.copy()
    for axis, source in enumerate(matching_axes(world_T_measured, world_T_perceived)):
        flipped = alignment[source, axis] < 0
        ab[index, axis] = prec.ab[index, source, ::-1] if flipped else prec.ab[index, source]
    return Precedence(mb=prec.mb.copy(), ab=ab)
