"""The packing cell's fixed geometry: robot base, table, source area, target container.

World frame: the simulator's (``tapnet_sim.config``): origin on the floor, z up, metres. The robot's
``base_link`` is at ``world_T_base`` on a pedestal that stands on the table; the source area, with its low
walls, lies on the table on one side of the robot (-y), the open-top container on the other (+y). The
container frame has its origin at the inner floor's minimum corner and the world's axes: the frame the
packing core's placements are given in. The defaults are the simulator's default cell; another cell is
``CellLayout(**tapnet_sim.workspace.motion_layout_params(config))``, plain numbers, so that neither
package imports the other.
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


def _box(name: str, lo, hi) -> Obstacle:
    """An axis-aligned obstacle between the corners ``lo`` and ``hi`` (3,), world frame."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return Obstacle(name, translation(*(lo + hi) / 2.0), hi - lo)


@dataclass(frozen=True)
class CellLayout:
    """Where the robot, table, source area and container are, in the world frame (metres)."""

    world_T_base: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0),
                                                   (0.0, 0.0, 1.0, 1.35), (0.0, 0.0, 0.0, 1.0))
    """Pose of the robot's base_link, 4x4 rows: on a 0.6 m pedestal on the 0.75 m table by default."""
    table_top_z_m: float = 0.75
    """Height of the table top."""
    table_min_xy: tuple[float, float] = (-0.8, -1.1)
    """Minimum corner of the table top (x, y)."""
    table_max_xy: tuple[float, float] = (0.8, 1.1)
    """Maximum corner of the table top (x, y)."""
    slab_thickness_m: float = 0.04
    """Thickness of the slab that stands for the table, below its top."""
    pedestal_side_m: float = 0.18
    """Side of the square pedestal under the robot base, centred below it."""
    source_min_xy: tuple[float, float] = (-0.35, -0.74)
    """Minimum corner of the source area on the table (x, y)."""
    source_max_xy: tuple[float, float] = (0.35, -0.18)
    """Maximum corner of the source area (x, y)."""
    source_wall_height_m: float = 0.25
    """Height of the walls just outside the source area, above the table; 0 for none."""
    source_wall_m: float = 0.01
    """Thickness of those walls."""
    container_min_corner: tuple[float, float, float] = (-0.2, 0.32, 0.76)
    """The container frame's origin: its inner floor's minimum corner, world frame."""
    container_size_m: tuple[float, float, float] = (0.4, 0.4, 0.4)
    """Inner length (x), width (y) and wall height (z) of the container."""
    wall_thickness_m: float = 0.01
    """Thickness of the container walls and floor plate."""
    home_q: tuple[float, ...] = (3.1416, -1.5708, 1.5708, -1.5708, -1.5708, 0.0)
    """Rest configuration, radians: the simulator's start, arm over the back of the table."""

    @property
    def world_T_container(self) -> np.ndarray:
        """Pose of the container frame (inner floor's minimum corner), 4x4."""
        return translation(*self.container_min_corner)

    @property
    def container_top_z(self) -> float:
        """World height of the container's rim, metres."""
        return self.container_min_corner[2] + self.container_size_m[2]

    def obstacles(self) -> list[Obstacle]:
        """Table, pedestal, source walls, container floor and walls as oriented boxes.

        The pedestal reaches up to the robot base, as the simulator's does: the parts on the base stand on
        it and are never checked against obstacles (``CollisionChecker.fixed_parts``), while a forearm
        folded down past the base meets its top edge (a pedestal 1 cm short let a pick press the forearm
        into it).
        """
        z0, t, w = self.table_top_z_m, self.slab_thickness_m, self.wall_thickness_m
        (tx0, ty0), (tx1, ty1) = self.table_min_xy, self.table_max_xy
        base = np.asarray(self.world_T_base, dtype=float)[:3, 3]
        half = self.pedestal_side_m / 2.0
        out = [_box("table", (tx0, ty0, z0 - t), (tx1, ty1, z0)),
               _box("pedestal", (base[0] - half, base[1] - half, z0), (base[0] + half, base[1] + half, base[2]))]
        if self.source_wall_height_m > 0:
            (x0, y0), (x1, y1), sw, top = self.source_min_xy, self.source_max_xy, self.source_wall_m, \
                z0 + self.source_wall_height_m
            out += [_box("source wall -x", (x0 - sw, y0 - sw, z0), (x0, y1 + sw, top)),
                    _box("source wall +x", (x1, y0 - sw, z0), (x1 + sw, y1 + sw, top)),
                    _box("source wall -y", (x0, y0 - sw, z0), (x1, y0, top)),
                    _box("source wall +y", (x0, y1, z0), (x1, y1 + sw, top))]
        (cx, cy, cz), (lx, ly, lz) = self.container_min_corner, self.container_size_m
        top = cz + lz
        out += [_box("container floor", (cx - w, cy - w, cz - w), (cx + lx + w, cy + ly + w, cz)),
                _box("container wall -x", (cx - w, cy - w, cz), (cx, cy + ly + w, top)),
                _box("container wall +x", (cx + lx, cy - w, cz), (cx + lx + w, cy + ly + w, top)),
                _box("container wall -y", (cx, cy - w, cz), (cx + lx, cy, top)),
                _box("container wall +y", (cx, cy + ly, cz), (cx + lx, cy + ly + w, top))]
        return out

    def packed_obstacles(self, slots, metres_per_unit: float) -> list[Obstacle]:
        """The boxes packed in the container as obstacles, one per ``(pick, corner, extent)`` slot (grid units
        of the container frame): fixed like its walls, at the extents the cell packed them in."""
        origin = np.asarray(self.container_min_corner, float)
        return [_box(f"packed box {pick}", origin + np.asarray(corner, float) * metres_per_unit,
                     origin + (np.asarray(corner, float) + np.asarray(extent, float)) * metres_per_unit)
                for pick, corner, extent in slots]
