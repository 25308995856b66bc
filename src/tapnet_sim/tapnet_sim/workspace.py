"""The static part of the cell: floor, table, robot pedestal, the source area's low walls and the containers.

Each container is one static pybullet body (a floor plate and four walls), so the segmentation image names
it with a single id. Its grid frame, `world_T_grid`, has its origin at the inner floor's min corner and the
world's axes: a placement at integer grid position (x, y, z) units lands at world_T_grid @ scale.to_m(x, y, z).
"""
from dataclasses import dataclass
from typing import Optional

import numpy as np
import pybullet as p

from tapnet_sim.config import ContainerConfig, SimConfig
from tapnet_sim.frames import translation


class UnreachableError(ValueError):
    """A container or the source area lies (partly) outside the robot's reach."""


@dataclass(frozen=True)
class Container:
    """A spawned container: its pybullet body and where its inside is."""

    body: int
    """pybullet body id."""
    world_T_grid: np.ndarray
    """(4, 4) pose of the inner floor's min corner, world axes (m)."""
    inner_size_m: np.ndarray
    """(3,) inner length, width, wall height (m)."""

    def contains(self, point_world: np.ndarray) -> bool:
        """Whether a (3,) world point (m) is above the inner floor and inside the walls' footprint."""
        local = point_world - self.world_T_grid[:3, 3]
        return bool(np.all(local[:2] >= 0) and np.all(local[:2] <= self.inner_size_m[:2]) and local[2] >= 0)


class Workspace:
    """Floor, table, pedestal and containers of `config`, spawned in pybullet client `client`."""

    def __init__(self, client: int, config: SimConfig):
        self.client = client
        self.config = config
        table = config.table
        check_reach("source area", config.source.centre_xy_m, config.source.size_xy_m, config)
        self.floor = self._static_boxes([((0.0, 0.0, -0.05), (10.0, 10.0, 0.1))], (0.5, 0.5, 0.5, 1))
        self.table = self._static_boxes(
            [((0.0, 0.0, table.top_z_m / 2), (*table.size_xy_m, table.top_z_m))], (0.62, 0.62, 0.6, 1))
        robot = config.robot
        pedestal_size = (robot.pedestal_side_m, robot.pedestal_side_m, robot.pedestal_height_m)
        self.pedestal = self._static_boxes(
            [((0.0, 0.0, table.top_z_m + robot.pedestal_height_m / 2), pedestal_size)], (0.3, 0.3, 0.3, 1))
        self.source_walls = self._source_walls()
        """pybullet body of the low walls around the source area, None when `AreaConfig.wall_height_m` is 0."""
        self.containers = tuple(self._container(i, c) for i, c in enumerate(config.containers))

    @property
    def world_T_robot_base(self) -> np.ndarray:
        """(4, 4) pose of the UR5e `base_link` (REP-103: x forward, z up) on top of the pedestal."""
        return translation((0.0, 0.0, self.config.table.top_z_m + self.config.robot.pedestal_height_m))

    def _source_walls(self) -> Optional[int]:
        """Four walls standing on the table just outside the source area's rectangle."""
        area, z0 = self.config.source, self.config.table.top_z_m
        if area.wall_height_m <= 0:
            return None
        (cx, cy), (lx, ly), wall, height = area.centre_xy_m, area.size_xy_m, area.wall_m, area.wall_height_m
        z = z0 + height / 2
        parts = [((cx - (lx + wall) / 2, cy, z), (wall, ly + 2 * wall, height)),
                 ((cx + (lx + wall) / 2, cy, z), (wall, ly + 2 * wall, height)),
                 ((cx, cy - (ly + wall) / 2, z), (lx, wall, height)),
                 ((cx, cy + (ly + wall) / 2, z), (lx, wall, height))]
        return self._static_boxes(parts, (0.55, 0.5, 0.42, 1))

    def _container(self, index: int, container: ContainerConfig) -> Container:
        inner = self.config.scale.to_m(container.inner_size_units)
        wall = container.wall_m
        check_reach(f"container {index}", container.centre_xy_m, inner[:2] + 2 * wall, self.config)
        cx, cy = container.centre_xy_m
        z0 = self.config.table.top_z_m
        outer_x, outer_y = inner[0] + 2 * wall, inner[1] + 2 * wall
        wall_z = z0 + wall + inner[2] / 2
        parts = [
            ((cx, cy, z0 + wall / 2), (outer_x, outer_y, wall)),
            ((cx - (inner[0] + wall) / 2, cy, wall_z), (wall, outer_y, inner[2])),
            ((cx + (inner[0] + wall) / 2, cy, wall_z), (wall, outer_y, inner[2])),
            ((cx, cy - (inner[1] + wall) / 2, wall_z), (inner[0], wall, inner[2])),
            ((cx, cy + (inner[1] + wall) / 2, wall_z), (inner[0], wall, inner[2])),
        ]
        body = self._static_boxes(parts, (0.35, 0.45, 0.7, 1))
        world_T_grid = translation((cx - inner[0] / 2, cy - inner[1] / 2, z0 + wall))
        return Container(body=body, world_T_grid=world_T_grid, inner_size_m=inner)

    def _static_boxes(self, parts, rgba) -> int:
        """One static body made of axis-aligned boxes given as (centre (3,), full size (3,)) in world (m)."""
        centres = [np.asarray(c, float) for c, _ in parts]
        halves = [np.asarray(s, float) / 2 for _, s in parts]
        origin = centres[0]
        offsets = [c - origin for c in centres]
        collision = p.createCollisionShapeArray(
            [p.GEOM_BOX] * len(parts), halfExtents=halves, collisionFramePositions=offsets,
            physicsClientId=self.client)
        visual = p.createVisualShapeArray(
            [p.GEOM_BOX] * len(parts), halfExtents=halves, visualFramePositions=offsets,
            rgbaColors=[rgba] * len(parts), physicsClientId=self.client)
        body = p.createMultiBody(0, collision, visual, basePosition=origin, physicsClientId=self.client)
        p.changeDynamics(body, -1, lateralFriction=self.config.physics.friction, physicsClientId=self.client)
        return body


def motion_layout_params(config: SimConfig) -> dict:
    """The cell of `config` as keyword arguments of the motion planner's `CellLayout`: plain numbers only.

    World frame and metres are the simulator's; the container is `config.containers[0]`. Keeping this here
    (the simulator knows its cell) lets the planner describe the same cell without importing the simulator.
    """
    table, area, robot = config.table, config.source, config.robot
    container = config.containers[0]
    inner = config.scale.to_m(container.inner_size_units)
    base_z = table.top_z_m + robot.pedestal_height_m
    half_table, half_area = np.asarray(table.size_xy_m) / 2, np.asarray(area.size_xy_m) / 2
    params = {
        "world_T_base": tuple(tuple(float(v) for v in row) for row in translation((0.0, 0.0, base_z))),
        "table_top_z_m": float(table.top_z_m),
        "table_min_xy": tuple(float(v) for v in -half_table),
        "table_max_xy": tuple(float(v) for v in half_table),
        "pedestal_side_m": float(robot.pedestal_side_m),
        "source_min_xy": tuple(float(v) for v in np.asarray(area.centre_xy_m) - half_area),
        "source_max_xy": tuple(float(v) for v in np.asarray(area.centre_xy_m) + half_area),
        "source_wall_height_m": float(area.wall_height_m),
        "source_wall_m": float(area.wall_m),
        "container_min_corner": (float(container.centre_xy_m[0] - inner[0] / 2),
                                 float(container.centre_xy_m[1] - inner[1] / 2),
                                 float(table.top_z_m + container.wall_m)),
        "container_size_m": tuple(float(v) for v in inner),
        "wall_thickness_m": float(container.wall_m),
        "home_q": tuple(float(v) for v in robot.home_q_rad),
    }
    return {name: _rounded(value) for name, value in params.items()}


def _rounded(value):
    """Floats (nested in tuples) rounded to 1e-9: the sums above leave float noise in the last digit."""
    return tuple(_rounded(v) for v in value) if isinstance(value, tuple) else round(value, 9)


def check_reach(name: str, centre_xy_m, size_xy_m, config: SimConfig) -> None:
    """Raise UnreachableError unless every corner of the rectangle lies in the robot's reach annulus.

    The robot base axis is the world z axis; reach is the horizontal distance from it, bounded by
    `RobotConfig.min_reach_m` and `max_reach_m`. A necessary check, not a full kinematic one.
    """
    half = np.asarray(size_xy_m, float) / 2
    corners = np.asarray(centre_xy_m, float) + half * np.array([[-1, -1], [-1, 1], [1, -1], [1, 1]])
    distances = np.linalg.norm(corners, axis=1)
    robot = config.robot
    if distances.max() > robot.max_reach_m:
        raise UnreachableError(
            f"{name} at centre {tuple(centre_xy_m)} m: its farthest corner is {distances.max():.3f} m from the "
            f"robot base axis, beyond max_reach_m {robot.max_reach_m} m")
    nearest = _distance_to_rectangle(np.zeros(2), corners.min(axis=0), corners.max(axis=0))
    if nearest < robot.min_reach_m:
        raise UnreachableError(
            f"{name} at centre {tuple(centre_xy_m)} m comes within {nearest:.3f} m of the robot base axis, "
            f"inside min_reach_m {robot.min_reach_m} m")


def _distance_to_rectangle(point: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    return float(np.linalg.norm(point - np.clip(point, lo, hi)))
