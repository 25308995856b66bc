"""Physics stability check: place a box at a pose, let physics run, measure how far everything moved.

The packing policy's own stability rule is geometric (support area under the box); this check is the
physical ground truth it is evaluated against. With `keep=False` the scene is restored afterwards, so a
candidate placement can be tried without changing the scene.
"""
from dataclasses import dataclass

import numpy as np
import pybullet as p

from tapnet_sim.scene import Scene


@dataclass(frozen=True)
class StabilityReport:
    """Motion caused by one placement."""

    placed_displacement_m: float
    """How far the placed box's centre moved from the commanded pose (m)."""
    placed_rotation_rad: float
    """Angle of the placed box's rotation away from the commanded orientation (rad)."""
    others_max_displacement_m: float
    """Largest centre displacement of any other box (m)."""
    box_id: int
    """Id of the placed box when kept, -1 when the scene was restored."""

    def stable(self, tolerance_m: float = 0.005, tolerance_rad: float = 0.05) -> bool:
        """Whether nothing moved more than `tolerance_m` and the box turned less than `tolerance_rad`."""
        return (self.placed_displacement_m <= tolerance_m and self.others_max_displacement_m <= tolerance_m
                and self.placed_rotation_rad <= tolerance_rad)


def check_placement(scene: Scene, size_units, world_T_box: np.ndarray, duration_s: float = 0.5,
                    keep: bool = False) -> StabilityReport:
    """Spawn a box of (3,) int size at (4, 4) `world_T_box`, step `duration_s` of physics, report the motion."""
    client = scene.client
    state = None if keep else p.saveState(physicsClientId=client)
    before = np.array([scene.world_T_box(i)[:3, 3] for i in range(len(scene.box_bodies))]).reshape(-1, 3)
    box_id = scene.spawn_box(np.asarray(size_units), world_T_box)
    scene.step(duration_s)
    after = scene.world_T_box(box_id)
    others = np.array([scene.world_T_box(i)[:3, 3] for i in range(len(before))]).reshape(-1, 3)
    relative = world_T_box[:3, :3].T @ after[:3, :3]
    report = StabilityReport(
        placed_displacement_m=float(np.linalg.norm(after[:3, 3] - world_T_box[:3, 3])),
        placed_rotation_rad=float(np.arccos(np.clip((np.trace(relative) - 1) / 2, -1.0, 1.0))),
        others_max_displacement_m=float(np.linalg.norm(others - before, axis=1).max(initial=0.0)),
        box_id=box_id if keep else -1)
    if not keep:
        scene.remove_last_box()
        p.restoreState(state, physicsClientId=client)
        p.removeState(state, physicsClientId=client)
    return report
