"""What one pick-and-place plan is checked against, and the heights a held box must pass over.

The obstacles come twice: enlarged by the grasp's size margin (what the arm and the held box must
clear) and at their detected sizes (what a box rising past a neighbour it touched must clear). Poses
are 4x4 in the world frame, sizes full extents in metres.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .collision import Obstacle
from .grasp import Grasp, GraspConfig


@dataclass
class PlanScene:
    """What one plan is checked against, and how high a held box must pass over it."""

    obstacles: list[Obstacle]
    """The cell and the other boxes (with the size margin)."""
    detected: list[Obstacle]
    """The same, the boxes at their detected sizes (without the margin)."""
    target: Obstacle
    """The box to pick, where it lies."""
    under_cup: Obstacle
    """The target as an obstacle of the arm before the grasp: its grasped face where it was detected
    (``cup_side_trimmed``), so the cup's tip rests on it at the grasp without touching."""
    reach_m: float
    """Horizontal distance from the TCP within which an obstacle counts as under the held box, metres."""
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
