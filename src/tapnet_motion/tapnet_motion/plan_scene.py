"""What one pick-and-place plan is checked against, and the heights a held box must pass over.

The obstacles come twice: enlarged by the grasp's size margin (what the arm and the held box must
clear) and at their detected sizes (what a box rising past a neighbour it touched must clear). Poses
are 4x4 in the world frame, sizes full extents in metres.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .collision import Obstacle, box_contact
from .grasp import Grasp, GraspConfig


@dataclass
class PlanScene:
    """What one plan is checked against, and how high a held box must pass over it."""

    obstacles: list[Obstacle]
    """The cell and the other boxes (with the size margin)."""
    detected: list[Obstacle]
    """The same, the boxes at their detected sizes (without the margin)."""
    target: Obstacle
    """The box to pick, where it lies (with the size margin)."""
    target_detected: Obstacle
    """The same at its detected size."""
    under_cup: Obstacle
    """The target as an obstacle of the arm before the grasp: its grasped face where it was detected
    (``cup_side_trimmed``), so the cup's tip rests on it at the grasp without touching."""
    reach_m: float
    """Horizontal distance from the TCP within which an obstacle counts as under the held box, metres."""
    near: frozenset[str] = frozenset()
    """Obstacles that come within the lines' tolerance of the target at enlarged sizes without touching it
    or lying over it: the lift out of the pile counts them between detected sizes, as it does those the
    target touches, or a neighbour just beyond the margins would stop a lift that clears it by
    millimetres."""
    tops: np.ndarray = field(init=False, repr=False)
    """``(o + 1,)`` highest point of each obstacle, then of the target, world z."""
    footprints: np.ndarray = field(init=False, repr=False)
    """``(o + 1, 2, 2)`` minimum and maximum corner of each one's world-axis bounding box, horizontally."""

    def __post_init__(self):
        every = self.obstacles + [self.target]
        self.tops = np.array([top_z(ob.world_T_box, ob.size_m) for ob in every])
        self.footprints = np.array([footprint(ob) for ob in every])

    def top_z_beside(self, margin_m: float) -> float:
        """Highest top of the obstacles whose footprint comes within ``margin_m`` of the target's (the
        target's own included), world z: what the target must rise above before it can move sideways."""
        lo, hi = self.footprints[-1]
        beside = np.all(self.footprints[:, 0] < hi + margin_m, axis=1) & np.all(self.footprints[:, 1] > lo - margin_m,
                                                                                axis=1)
        return float(self.tops[beside].max())

    def over_target(self) -> frozenset[str]:
        """Names of the obstacles lying over the target: their lowest point above its centre, world z."""
        centre_z = self.target.world_T_box[2, 3]
        return frozenset(ob.name for ob in self.obstacles if bottom_z(ob.world_T_box, ob.size_m) > centre_z)

    def overhanging(self, over: frozenset[str], depth_m: float) -> str | None:
        """The first of the obstacles ``over`` (lying over the target) whose top view overlaps the target's
        by more than ``depth_m`` (they at detected sizes, the target with its margin), or None: the paper's
        movement block, which holds the target down whatever the straight lift out of the pile meets first
        (a wall a millimetre away)."""
        return next((ob.name for ob in self.detected
                     if ob.name in over and top_views_overlap(ob, self.target, depth_m)), None)

    def leaning_over(self, depth_m: float) -> str | None:
        """The first box with part of it over the target's top view (shrunk by ``depth_m``) and all of that
        part above the target's centre, or None: a box leaning on the target's side with its upper edge
        over the target's top. Its lowest point lies beside the target, below its centre, so it is not one
        of ``over_target``; the target rising straight up meets it all the same."""
        target = self.target
        centre_z = target.world_T_box[2, 3]
        for ob in self.detected:
            if not ob.name.startswith("box ") or not top_views_overlap(ob, target, depth_m):
                continue
            points = box_points(ob)
            inside = within_top_view(target, points[:, :2], depth_m)
            if inside.any() and points[inside, 2].min() > centre_z:
                return ob.name
        return None

    def resting_on(self, touch_m: float, min_normal_z: float) -> str | None:
        """The first box at detected sizes that lies in part on the target (at its detected size), or None:
        one within ``touch_m`` of it whose contact normal, from the target out, rises at least
        ``min_normal_z``. A box leaning on a tilted target's upper side is carried by it there, lower
        than ``over_target`` and not over its top: the target rising straight up pushes it up, and an
        escape sideways drags it along."""
        for ob in self.detected:
            if ob.name.startswith("box "):
                distance, normal = box_contact(self.target_detected, ob)
                if distance <= touch_m and normal[2] >= min_normal_z:
                    return ob.name
        return None

    def clear_z_near(self, xy: np.ndarray, extra_m: float) -> float:
        """Highest top of the obstacles (target included) whose footprint comes within ``reach_m`` of
        ``xy`` (2,), plus ``extra_m``: where a held box or the tool passes over them, world z."""
        gap = np.maximum(np.maximum(self.footprints[:, 0] - xy, xy - self.footprints[:, 1]), 0.0)
        near = np.linalg.norm(gap, axis=1) < self.reach_m
        return float(self.tops[near].max()) + extra_m if near.any() else -np.inf


def cup_side_trimmed(name: str, world_T_box: np.ndarray, grasp: Grasp, config: GraspConfig) -> Obstacle:
    """The box that ``grasp`` holds, at ``world_T_box`` (4x4), as an obstacle of the tool: enlarged by the size
    margin as every obstacle is, but for its grasped face, which stays where it was detected, half the
    margin below the TCP. The cup's tip meets it there at the grasp and at release without a contact, and
    any other part of it counts."""
    a, trim = grasp.state // 2, config.size_margin_m / 2.0
    size_m = np.array(grasp.size_m, dtype=float)
    size_m[a] -= trim
    box_T_trimmed = np.eye(4)
    box_T_trimmed[a, 3] = -grasp.side * trim / 2.0
    return Obstacle(name, world_T_box @ box_T_trimmed, size_m)


def away_from(ob: Obstacle, point: np.ndarray) -> np.ndarray:
    """Vector (3,) from the point of obstacle ``ob`` nearest ``point`` (3,) to ``point``, world frame."""
    R, half = ob.world_T_box[:3, :3], np.asarray(ob.size_m) / 2.0
    local = R.T @ (point - ob.world_T_box[:3, 3])
    return R @ (local - np.clip(local, -half, half))


def cleared_of(ob: Obstacle, target: Obstacle, depth_m: float, gap_m: float) -> Obstacle:
    """``ob`` cut back along one of its axes, by as little as that takes, to ``gap_m`` clear of ``target``;
    ``ob`` itself where the two overlap by at most ``depth_m`` or the cut would leave nothing.

    Two boxes cannot be in one place. Where perception puts a neighbour into the box to be picked (a hidden
    extent guessed, a side cut short by an occluder, the picked box re-measured taller while held), the
    neighbour's estimate is the wrong one, and kept it would stop every lift of the target where it starts.
    Its face is known only to lie short of where it was seen, so it goes ``gap_m`` beyond the target's
    (the planner's size margins, within which a neighbour would count as touching the target).
    """
    if box_contact(ob, target)[0] >= -depth_m:
        return ob
    half = np.asarray(ob.size_m, dtype=float) / 2.0
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    corners = target.world_T_box[:3, 3] + (signs * (np.asarray(target.size_m) / 2.0)) @ target.world_T_box[:3, :3].T
    local = (corners - ob.world_T_box[:3, 3]) @ ob.world_T_box[:3, :3]  # the target's corners in ob's frame
    cuts = np.stack([half - local.min(axis=0), local.max(axis=0) + half]) + gap_m  # (2, 3): its + and - faces back
    side, axis = np.unravel_index(np.argmin(cuts), cuts.shape)
    cut = cuts[side, axis]
    if cut >= 2.0 * half[axis]:
        return ob
    size = 2.0 * half
    size[axis] -= cut
    world_T_box = ob.world_T_box.copy()
    world_T_box[:3, 3] -= (1.0 if side == 0 else -1.0) * cut / 2.0 * ob.world_T_box[:3, axis]
    return Obstacle(ob.name, world_T_box, size)


def top_view(ob: Obstacle) -> np.ndarray:
    """``(8, 2)`` horizontal positions of an obstacle's corners, whose convex hull is its top view."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    corners = ob.world_T_box[:3, 3] + (signs * (np.asarray(ob.size_m) / 2.0)) @ ob.world_T_box[:3, :3].T
    return corners[:, :2]


def box_points(ob: Obstacle, per_axis: int = 9) -> np.ndarray:
    """``(per_axis ** 3, 3)`` points on a grid through an obstacle's volume, corners included, world frame."""
    steps = np.linspace(-0.5, 0.5, per_axis)
    grid = np.stack(np.meshgrid(steps, steps, steps, indexing="ij"), -1).reshape(-1, 3) * np.asarray(ob.size_m)
    return ob.world_T_box[:3, 3] + grid @ ob.world_T_box[:3, :3].T


def top_view_normals(ob: Obstacle) -> list[np.ndarray]:
    """Unit normals (2,) of an obstacle's top-view edges. Each edge is a box edge seen from above, so
    they are the normals of the box axes' horizontal parts (three, tilted or not; a vertical axis's
    edges are points from above and give none)."""
    normals = []
    for k in range(3):
        axis = np.array([-ob.world_T_box[1, k], ob.world_T_box[0, k]])
        norm = np.linalg.norm(axis)
        if norm >= 1e-9:
            normals.append(axis / norm)
    return normals


def within_top_view(ob: Obstacle, xy: np.ndarray, inset_m: float = 0.0) -> np.ndarray:
    """Which horizontal points ``xy`` (n, 2) lie in an obstacle's top view shrunk by ``inset_m``: where
    its slabs across its edge normals meet."""
    corners = top_view(ob)
    inside = np.ones(len(xy), bool)
    for normal in top_view_normals(ob):
        span, along = corners @ normal, xy @ normal
        inside &= (along > span.min() + inset_m) & (along < span.max() - inset_m)
    return inside


def top_views_overlap(a: Obstacle, b: Obstacle, depth_m: float = 0.0) -> bool:
    """Whether the top views of two oriented boxes overlap by more than ``depth_m`` across every
    direction that could separate them: the edge normals of both (separating axes of convex polygons)."""
    pa, pb = top_view(a), top_view(b)
    for normal in top_view_normals(a) + top_view_normals(b):
        ra, rb = pa @ normal, pb @ normal
        if min(ra.max(), rb.max()) - max(ra.min(), rb.min()) <= depth_m:
            return False
    return True


def footprint(ob: Obstacle) -> tuple[np.ndarray, np.ndarray]:
    """Minimum and maximum corner (2,) each of an obstacle's world-axis bounding box, horizontally."""
    half = (np.abs(ob.world_T_box[:3, :3]) @ (np.asarray(ob.size_m) / 2.0))[:2]
    return ob.world_T_box[:2, 3] - half, ob.world_T_box[:2, 3] + half


def top_z(world_T_box: np.ndarray, size_m) -> float:
    """Highest point of a box in the world, metres."""
    return float(world_T_box[2, 3] + np.abs(world_T_box[2, :3]) @ (np.asarray(size_m) / 2.0))


def bottom_z(world_T_box: np.ndarray, size_m) -> float:
    """Lowest point of a box in the world, metres."""
    return float(world_T_box[2, 3] - np.abs(world_T_box[2, :3]) @ (np.asarray(size_m) / 2.0))
