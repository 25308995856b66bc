"""The packing cell's fixed geometry: robot base, source table and target container.

World frame: origin at the robot's ``base_link`` (its mounting plate), z up, x pointing from the robot
to the source table, metres. The robot stands on a pedestal whose top is level with the table top at
z = 0. The source table lies in front of the robot (+x); the container stands beside it (+y), on the
same level, open at the top; its frame has its origin at the inner floor's minimum corner and its axes
along the world's, which is the frame the packing core's placements are given in. Everything lies inside
the UR5e's 0.85 m reach with the tool pointing down.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .collision import Obstacle


def translation(x: float, y: float, z: float) -> np.ndarray:
    """A 4x4 pose with identity rotation at ``(x, y, z)``."""
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


@dataclass(frozen=True)
class CellLayout:
    """Where the robot, table and container are, in the world frame (metres)."""

    base_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Position of the robot's base_link in the world; its axes are the world's."""
    table_min_xy: tuple[float, float] = (0.30, -0.45)
    """Minimum corner of the source table top (x, y)."""
    table_max_xy: tuple[float, float] = (0.75, 0.10)
    """Maximum corner of the source table top (x, y)."""
    slab_thickness_m: float = 0.04
    """Thickness of the table and of the container's floor, both modelled as slabs below z = 0."""
    container_min_corner: tuple[float, float, float] = (0.08, 0.34, 0.0)
    """The container frame's origin: its inner floor's minimum corner, world frame."""
    container_size_m: tuple[float, float, float] = (0.36, 0.30, 0.20)
    """Inner length (x), width (y) and wall height (z) of the container."""
    wall_thickness_m: float = 0.01
    """Thickness of the container walls."""
    home_q: tuple[float, ...] = (-0.2, -1.9, 1.9, -1.571, -1.571, 0.0)
    """Rest configuration between picks, radians: elbow up, cup pointing down between table and container."""

    @property
    def world_T_base(self) -> np.ndarray:
        """Pose of the robot's base_link, 4x4."""
        return translation(*self.base_xyz)

    @property
    def world_T_container(self) -> np.ndarray:
        """Pose of the container frame (inner floor's minimum corner), 4x4."""
        return translation(*self.container_min_corner)

    @property
    def container_top_z(self) -> float:
        """World height of the container's rim, metres."""
        return self.container_min_corner[2] + self.container_size_m[2]

    def obstacles(self) -> list[Obstacle]:
        """The table, container floor and the container's four walls as oriented boxes."""
        t, w = self.slab_thickness_m, self.wall_thickness_m
        (x0, y0), (x1, y1) = self.table_min_xy, self.table_max_xy
        cx, cy, cz = self.container_min_corner
        lx, ly, lz = self.container_size_m
        table = Obstacle("table", translation((x0 + x1) / 2, (y0 + y1) / 2, -t / 2), np.array([x1 - x0, y1 - y0, t]))
        floor = Obstacle("container floor", translation(cx + lx / 2, cy + ly / 2, cz - t / 2),
                         np.array([lx + 2 * w, ly + 2 * w, t]))
        walls = [
            Obstacle("container wall -x", translation(cx - w / 2, cy + ly / 2, cz + lz / 2), np.array([w, ly, lz])),
            Obstacle("container wall +x", translation(cx + lx + w / 2, cy + ly / 2, cz + lz / 2), np.array([w, ly, lz])),
            Obstacle("container wall -y", translation(cx + lx / 2, cy - w / 2, cz + lz / 2),
                     np.array([lx + 2 * w, w, lz])),
            Obstacle("container wall +y", translation(cx + lx / 2, cy + ly + w / 2, cz + lz / 2),
                     np.array([lx + 2 * w, w, lz])),
        ]
        return [table, floor, *walls]
