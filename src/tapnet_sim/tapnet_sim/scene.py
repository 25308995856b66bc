"""Source boxes: spawning them casually stacked or in an axis-aligned layout, settling, ground truth.

Box ids are 0, 1, ... in spawn order; they are what the segmentation image and ground_truth.json name.
Sizes come in integer grid units ((n, 3), as the benchmark's generators give them) and become metres through
`SimConfig.scale` only. Each box's shapes are `LookConfig.seam_m` smaller than nominal along every axis.
"""
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
import pybullet as p

from tapnet_sim.config import SimConfig
from tapnet_sim.drop import choose_drop, height_map
from tapnet_sim.frames import matrix_from_pose, pose_from_matrix, translation
from tapnet_sim.looks import box_rgba, box_visual, cardboard_texture
from tapnet_sim.workspace import Workspace

PUT_BACK_ROUNDS = 3
"""Most rounds of putting boxes that fell out of the source area, or came to rest against the robot or
anything else outside the pile, back onto the pile."""
DROP_BATCH = 4
"""Boxes let go together, at spots that do not overlap, before the pile is waited for and read again."""
DROP_WAIT_MAX_S = 0.25
"""Longest simulated wait for a batch to come (nearly) to rest before the next one drops (s)."""
DROP_REST_SPEED_MPS = 0.05
"""Between batches the pile counts as resting once every box moves slower than this (m/s) ..."""
DROP_REST_SPIN_RADPS = 0.5
"""... and turns slower than this (rad/s): close enough for the next batch to land on; the final settle
uses `PhysicsConfig`'s strict thresholds."""


class SpawnError(ValueError):
    """A box cannot be spawned: bad size, larger than the source area, outside it, or overlapping another."""


@dataclass(frozen=True)
class BoxTruth:
    """Ground truth of one box."""

    box_id: int
    """Index in spawn order."""
    size_units: np.ndarray
    """(3,) int nominal size in grid units, along the box's own x, y, z."""
    size_m: np.ndarray
    """(3,) nominal size in metres."""
    world_T_box: np.ndarray
    """(4, 4) pose of the box centre, axes along its edges."""


@dataclass(frozen=True)
class SettleReport:
    """How a settle ended."""

    settled: bool
    """Every box came to rest before `PhysicsConfig.settle_max_s`."""
    sim_time_s: float
    """Simulated time stepped (s)."""


class Scene(Workspace):
    """The workspace plus the source boxes spawned into it."""

    def __init__(self, client: int, config: SimConfig):
        super().__init__(client, config)
        self.box_bodies: list[int] = []
        self.box_sizes_units: list[np.ndarray] = []
        self._probes: dict[tuple, int] = {}
        self._texture = cardboard_texture(client) if config.look.style == "cardboard" else None
        self.arm_brake: Optional[Callable[[], Callable[[], None]]] = None
        """Set by the cell once its robot exists (`Robot.braked`): what holds the idle arm while boxes settle."""

    # ---- spawning --------------------------------------------------------------------------------------
    def add_boxes_stacked(self, sizes_units, rng: np.random.Generator) -> SettleReport:
        """Drop boxes of (n, 3) int sizes casually into the source area and let them settle.

        `DROP_BATCH` boxes at a time are let go just above the lowest part of the pile (see `drop.py`: a
        large face down, a small yaw and tilt, the whole footprint over the area) at spots that do not
        overlap; the next batch drops once the pile nearly rests (or `DROP_WAIT_MAX_S` passed), and a final
        settle waits for full rest. The pile stands well above the low walls (20 RAND boxes make one about
        0.8 m tall, as tall as the benchmark's own source layout), so a tower of it may still topple: boxes
        whose centre then lies outside the area, or that lean on the robot or its pedestal (`_in_pile`),
        are put back onto the pile the same way, up to `PUT_BACK_ROUNDS` times, as the person emptying
        the cartons would.
        """
        sizes = self._checked_sizes(sizes_units)
        area = self.config.source
        too_big = np.flatnonzero(sizes.max(axis=1) * self.config.scale.metres_per_unit > min(area.size_xy_m))
        if too_big.size:
            raise SpawnError(f"box {int(too_big[0])} of size {sizes[too_big[0]].tolist()} units is larger than "
                             f"the source area {area.size_xy_m} m")
        first = len(self.box_bodies)
        simulated = self._drop_in_batches(list(sizes), lambda k, pose: self.spawn_box(sizes[k], pose), rng)
        report = self.settle()
        for _ in range(PUT_BACK_ROUNDS):
            strays = [i for i in range(first, len(self.box_bodies)) if not self._in_pile(i)]
            if not strays:
                break
            simulated += report.sim_time_s + self._drop_in_batches(
                [self.box_sizes_units[i] for i in strays], lambda k, pose: self.move_box(strays[k], pose), rng,
                moving=strays)
            report = self.settle()
        return SettleReport(report.settled, simulated + report.sim_time_s)

    def _drop_in_batches(self, sizes: list, let_go, rng: np.random.Generator, moving=()) -> float:
        """Let go boxes of `sizes` (units) in batches, `let_go(k, world_T_box)` putting the k-th in its drop
        pose; `moving` lists box ids being put back, left out of the pile. Returns the simulated time (s)."""
        area, simulated, k = self.config.source, 0.0, 0
        while k < len(sizes):
            boxes = [box for box in self.boxes() if box.box_id not in moving]
            pile = height_map(np.reshape([box.world_T_box for box in boxes], (-1, 4, 4)),
                              np.reshape([box.size_m / 2 for box in boxes], (-1, 3)), area, self.config.table.top_z_m)
            taken = np.zeros(pile.top_z.shape, bool)
            for _ in range(DROP_BATCH):
                drop = (choose_drop(pile, self.config.scale.to_m(sizes[k]), rng, taken, to_centre=bool(moving))
                        if k < len(sizes) else None)
                if drop is None:
                    break
                let_go(k, drop)
                k += 1
            simulated += self._step_until_rest(DROP_WAIT_MAX_S, DROP_REST_SPEED_MPS, DROP_REST_SPIN_RADPS).sim_time_s
        return simulated

    def move_box(self, box_id: int, world_T_box: np.ndarray) -> None:
        """Put box `box_id` at `world_T_box`, at rest."""
        body = self.box_bodies[box_id]
        p.resetBasePositionAndOrientation(body, *pose_from_matrix(world_T_box), physicsClientId=self.client)
        p.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=self.client)

    def _in_source_area(self, box_id: int) -> bool:
        """Whether box `box_id`'s centre lies over the source area's rectangle."""
        area = self.config.source
        offset = self.world_T_box(box_id)[:2, 3] - np.asarray(area.centre_xy_m)
        return bool(np.all(np.abs(offset) <= np.asarray(area.size_xy_m) / 2))

    def _in_pile(self, box_id: int) -> bool:
        """Whether box `box_id` came to rest in the pile: its centre over the source area and touching
        nothing but other boxes, the table and the source walls. A box that settled leaning on the robot
        (a tall pile beside the arm's home pose) or on a container is put back like one that fell out:
        no cell starts with a box held up by the arm."""
        pile = set(self.box_bodies) | {self.table} | ({self.source_walls} if self.source_walls is not None else set())
        touched = {c[2] for c in p.getContactPoints(bodyA=self.box_bodies[box_id], physicsClientId=self.client)}
        return self._in_source_area(box_id) and touched <= pile

    def step(self, duration_s: float) -> None:
        """Run physics for `duration_s` of simulated time."""
        for _ in range(round(duration_s * self.config.physics.physics_hz)):
            p.stepSimulation(physicsClientId=self.client)

    def add_boxes_layout(self, sizes_units, min_corners_units) -> SettleReport:
        """Place axis-aligned boxes of (n, 3) int sizes at (n, 3) int min corners in the source grid frame.

        The source grid frame has its origin at the source area's min corner on the table top and the world's
        axes. Boxes must lie inside the area's footprint and must not overlap; they rest on what is below.
        """
        sizes = self._checked_sizes(sizes_units)
        corners = np.asarray(min_corners_units)
        if corners.shape != sizes.shape or not np.issubdtype(corners.dtype, np.integer):
            raise SpawnError(f"min corners must be integer grid units shaped like the sizes {sizes.shape}, "
                             f"got {corners.dtype} {corners.shape}")
        area_units = self.config.scale.to_units(self.config.source.size_xy_m)
        for i, (size, corner) in enumerate(zip(sizes, corners)):
            if np.any(corner < 0) or np.any(corner[:2] + size[:2] > area_units + 1e-9):
                raise SpawnError(f"box {i} at {corner.tolist()} of size {size.tolist()} units is outside the "
                                 f"source area of {area_units.tolist()} units")
            for j in range(i):
                if np.all(corner < corners[j] + sizes[j]) and np.all(corners[j] < corner + size):
                    raise SpawnError(f"box {i} at {corner.tolist()} overlaps box {j} at {corners[j].tolist()}")
        for size, corner in zip(sizes, corners):
            self.spawn_box(size, self.source_world_T_grid @ translation(self.config.scale.to_m(corner + size / 2)))
        return self.settle()

    @property
    def source_world_T_grid(self) -> np.ndarray:
        """(4, 4) pose of the source grid frame: the area's min corner on the table top, world axes."""
        area = self.config.source
        xy = np.asarray(area.centre_xy_m) - np.asarray(area.size_xy_m) / 2
        return translation((*xy, self.config.table.top_z_m))

    def _checked_sizes(self, sizes_units) -> np.ndarray:
        sizes = np.asarray(sizes_units)
        if sizes.ndim != 2 or sizes.shape[1] != 3 or not np.issubdtype(sizes.dtype, np.integer):
            raise SpawnError(f"box sizes must be an (n, 3) integer array of grid units, got {sizes.dtype} "
                             f"{sizes.shape}")
        bad = np.flatnonzero(np.any(sizes <= 0, axis=1))
        if bad.size:
            raise SpawnError(f"box {int(bad[0])} has a non-positive size {sizes[bad[0]].tolist()} units")
        return sizes

    def spawn_box(self, size_units: np.ndarray, world_T_box: np.ndarray) -> int:
        """Add one box of (3,) int size at (4, 4) `world_T_box` without settling; returns its id."""
        size_m = self.config.scale.to_m(size_units)
        half = (size_m - self.config.look.seam_m) / 2
        box_id = len(self.box_bodies)
        client = self.client
        collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
        visual = box_visual(client, half, box_rgba(box_id, self.config.look))
        position, orientation = pose_from_matrix(world_T_box)
        mass = self.config.physics.box_density_kgpm3 * float(np.prod(size_m))
        body = p.createMultiBody(mass, collision, visual, position, orientation, physicsClientId=client)
        p.changeDynamics(body, -1, lateralFriction=self.config.physics.friction, physicsClientId=client)
        if self._texture is not None:
            p.changeVisualShape(body, -1, textureUniqueId=self._texture, physicsClientId=client)
        self.box_bodies.append(body)
        self.box_sizes_units.append(np.asarray(size_units, dtype=np.int64))
        return box_id

    def remove_last_box(self) -> None:
        """Remove the most recently spawned box (ids of the others stay)."""
        p.removeBody(self.box_bodies.pop(), physicsClientId=self.client)
        self.box_sizes_units.pop()

    def remove_boxes(self) -> None:
        """Remove every box: the source is empty for the next scene."""
        while self.box_bodies:
            self.remove_last_box()

    # ---- physics ---------------------------------------------------------------------------------------
    def settle(self, max_s: Optional[float] = None) -> SettleReport:
        """Step physics until every box rests (see PhysicsConfig) or `max_s` (default `settle_max_s`) passed.

        Settling steps at `PhysicsConfig.settle_hz` (boxes alone need no finer step), then restores the
        control-rate step `physics_hz`.
        """
        physics = self.config.physics
        return self._step_until_rest(physics.settle_max_s if max_s is None else max_s, physics.settle_speed_mps,
                                     physics.settle_spin_radps)

    def _step_until_rest(self, max_s: float, speed_mps: float, spin_radps: float) -> SettleReport:
        """Step at `settle_hz` until every box moves slower than `speed_mps` and turns slower than `spin_radps`."""
        physics = self.config.physics
        max_steps = round(max_s * physics.settle_hz)
        check_every = max(1, physics.settle_hz // 60)
        hold = self.arm_brake() if self.arm_brake else lambda: None
        p.setTimeStep(1.0 / physics.settle_hz, physicsClientId=self.client)
        try:
            for step in range(check_every, max_steps + check_every, check_every):
                for _ in range(check_every):
                    p.stepSimulation(physicsClientId=self.client)
                    hold()
                if self._at_rest(speed_mps, spin_radps):
                    return SettleReport(True, step / physics.settle_hz)
            return SettleReport(False, max_steps / physics.settle_hz)
        finally:
            p.setTimeStep(1.0 / physics.physics_hz, physicsClientId=self.client)

    def _at_rest(self, speed_mps: float, spin_radps: float) -> bool:
        for body in self.box_bodies:
            linear, angular = p.getBaseVelocity(body, physicsClientId=self.client)
            if np.linalg.norm(linear) > speed_mps or np.linalg.norm(angular) > spin_radps:
                return False
        return True

    # ---- ground truth ----------------------------------------------------------------------------------
    def world_T_box(self, box_id: int) -> np.ndarray:
        """(4, 4) current pose of box `box_id`'s centre."""
        return matrix_from_pose(*p.getBasePositionAndOrientation(self.box_bodies[box_id], physicsClientId=self.client))

    def boxes(self) -> list[BoxTruth]:
        """Ground truth of every box, in id order."""
        return [BoxTruth(i, size.copy(), self.config.scale.to_m(size), self.world_T_box(i))
                for i, size in enumerate(self.box_sizes_units)]

    def top_is_free(self, box_id: int, inset: float = 0.6) -> bool:
        """Whether nothing lies on box `box_id`'s upward face: vertical rays down onto the face's centre and
        onto four points `inset` of the way to its corners all hit this box first."""
        world_T_box = self.world_T_box(box_id)
        half = self.config.scale.to_m(self.box_sizes_units[box_id]) / 2
        up = int(np.argmax(np.abs(world_T_box[2, :3])))
        u, v = (i for i in range(3) if i != up)
        points = []
        for su, sv in ((0, 0), (1, 1), (1, -1), (-1, 1), (-1, -1)):
            local = np.zeros(3)
            local[up] = np.sign(world_T_box[2, up]) * half[up]
            local[u], local[v] = su * inset * half[u], sv * inset * half[v]
            points.append(world_T_box[:3, :3] @ local + world_T_box[:3, 3])
        ends = np.array(points) - [0.0, 0.0, 1e-3]
        starts = ends + [0.0, 0.0, 2.0]
        hits = p.rayTestBatch(starts.tolist(), ends.tolist(), physicsClientId=self.client)
        return all(hit[0] == self.box_bodies[box_id] for hit in hits)

    def in_the_way(self, box_id: int, outward: np.ndarray, depth_m: float, tolerance_m: float) -> list[int]:
        """Ids of the other boxes reaching more than ``tolerance_m`` into the access volume of box ``box_id``'s
        face whose outward normal is nearest ``outward`` (world): the face extruded ``depth_m`` outward and
        shrunk by ``tolerance_m`` across, the room a gripper needs to take the box by that face.

        Judged by pybullet on the true boxes (a probe shape of that volume, in no body), so a pick that
        perception allowed because it missed a neighbour fails here as a real gripper would."""
        world_T_box = self.world_T_box(box_id)
        half = self.config.scale.to_m(self.box_sizes_units[box_id]) / 2
        alignment = world_T_box[:3, :3].T @ np.asarray(outward, float)
        axis = int(np.argmax(np.abs(alignment)))
        normal = world_T_box[:3, axis] * np.sign(alignment[axis])
        probe_half = np.maximum(half - tolerance_m, 1e-4)
        probe_half[axis] = depth_m / 2
        probe_pose = world_T_box.copy()
        probe_pose[:3, 3] += normal * (half[axis] + depth_m / 2)
        position, orientation = pose_from_matrix(probe_pose)
        shape = self._probe_shape(probe_half)
        return [other for other, body in enumerate(self.box_bodies) if other != box_id and any(
            point[8] < -tolerance_m for point in p.getClosestPoints(
                -1, body, 0.0, collisionShapeA=shape, collisionShapePositionA=position,
                collisionShapeOrientationA=orientation, physicsClientId=self.client))]

    def _probe_shape(self, half_m: np.ndarray) -> int:
        """A pybullet box shape of half extents ``half_m``, made once per size to a tenth of a millimetre
        (pybullet never frees a collision shape, and box sizes repeat)."""
        key = tuple(np.round(half_m, 4))
        if key not in self._probes:
            self._probes[key] = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(key), physicsClientId=self.client)
        return self._probes[key]

    def lying_on(self, box_id: int, min_normal_z: float = 0.5) -> list[int]:
        """Ids of the boxes that rest on box ``box_id``: touching it where its surface faces up (the contact
        normal on it, pointing to the other box, at least ``min_normal_z`` up). Lifting it would carry or
        drop them."""
        p.performCollisionDetection(physicsClientId=self.client)
        body = self.box_bodies[box_id]
        return [other for other, above in enumerate(self.box_bodies) if other != box_id and any(
            point[7][2] >= min_normal_z for point in p.getContactPoints(above, body, physicsClientId=self.client))]

    def first_contact(self, world_T_tip: np.ndarray, span_m: float) -> tuple[int, float]:
        """(body, offset m) of the first thing a suction cup at ``world_T_tip`` (z into the face it grasps)
        meets when it approaches along its axis from ``span_m`` before the planned contact to ``span_m``
        beyond it; the offset is how far past the planned contact (negative: before). (-1, nan) for nothing.

        This, not a match of perceived to true box geometry, is how the sim decides which box a plan takes:
        a wrong hidden extent or two boxes perceived as one then take what the cup really touches.
        """
        tip, axis = np.asarray(world_T_tip)[:3, 3], np.asarray(world_T_tip)[:3, 2]
        start, end = tip - span_m * axis, tip + span_m * axis
        body, _, fraction, _, _ = p.rayTest(start.tolist(), end.tolist(), physicsClientId=self.client)[0]
        return (body, (2.0 * fraction - 1.0) * span_m) if body >= 0 else (-1, float("nan"))

    def box_id_of_body(self, body: int) -> int:
        """Box id of pybullet body `body`, or -1 where it is not a box."""
        return self.box_bodies.index(body) if body in self.box_bodies else -1

    def container_contents(self) -> list[list[int]]:
        """For each container, the ids of the boxes whose centre is inside it."""
        centres = [self.world_T_box(i)[:3, 3] for i in range(len(self.box_bodies))]
        return [[i for i, c in enumerate(centres) if container.contains(c)] for container in self.containers]
