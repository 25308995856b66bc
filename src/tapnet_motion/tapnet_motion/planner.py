"""Pick and place of one box in a packing state: grasp, IK, a chain of rest-to-rest segments, collision check.

The chain, each segment starting and ending at rest:

    approach   start -> above the pre-grasp pose at the transfer clearance, then straight down to it;
               the pre-grasp pose is ``approach_distance_m`` out along the grasped face's normal
    descend    straight TCP line onto the face                                     (slow)
    grasp      dwell while the vacuum builds
    lift       straight up by ``approach_distance_m``                              (slow)
    raise      straight up until the held box clears every obstacle's top
    transfer   joint line to above the slot, at the same clearance; through a via pose higher up
               where that line collides (so is the approach's first move)
    lower      straight down to ``approach_distance_m`` above the slot
    place      straight down into the slot                                         (slow)
    release    dwell while the vacuum vents
    retreat    straight up by ``retreat_distance_m``, and on up to the transfer clearance, so the next
               approach starts above everything

Straight TCP lines are joint lines, split where they stray from the line (``linear.py``). Every motion
is checked for collisions of the arm, the tool and (while held) the box against the table, the container
and the other boxes; the held box may leave and reach its supports. Poses are 4x4 in the world frame
(``cell.py``), joints ``(6,)`` radians, times seconds from the start of the plan.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .cell import CellLayout
from .collision import CollisionChecker, CollisionConfig, Obstacle
from .grasp import Grasp, GraspConfig, GraspFailure, place_tool_pose, placed_box_poses, plan_grasp
from .kinematics import IkFailure, KinematicsConfig, Ur5eKinematics
from .linear import line_waypoints
from .trajectory import SampledTrajectory, Segment, SegmentPlanner, TrajectoryConfig, sample


@dataclass(frozen=True)
class PlannerConfig:
    """The pick-and-place motion and the configs of its parts."""

    approach_distance_m: float = 0.06
    """Pre-grasp stand-off from the grasped face along its normal, metres."""
    transfer_clearance_m: float = 0.08
    """During transfer the held box's lowest corner is this far above every obstacle's top, metres."""
    retreat_distance_m: float = 0.08
    """Straight-up retreat after release, metres."""
    line_tolerance_m: float = 0.002
    """Allowed TCP deviation from the straight lines near contact (descend, lift, place), metres."""
    free_line_tolerance_m: float = 0.03
    """Allowed TCP deviation from the straight lines away from contact (raise, lower, retreat), metres."""
    grasp_dwell_s: float = 0.15
    """Wait at contact for the vacuum to seal, seconds."""
    release_dwell_s: float = 0.15
    """Wait after venting for the box to come off the cup, seconds."""
    kinematics: KinematicsConfig = KinematicsConfig()
    """Arm model and IK tolerances."""
    grasp: GraspConfig = GraspConfig()
    """Size margin and grasp feasibility."""
    trajectory: TrajectoryConfig = TrajectoryConfig()
    """Joint limits of the time parametrisation."""
    collision: CollisionConfig = CollisionConfig()
    """Tool geometry and check resolution."""
    ik_branches: int = 4
    """IK branches at the pick tried per tool turn, nearest the start first."""
    via_heights_m: tuple[float, ...] = (0.05, 0.2)
    """A free move that collides is retried through a via pose this much above its higher end, metres."""
    via_radius_m: float = 0.5
    """Distance of that via pose's TCP from the base axis, metres: out where the arm is stretched comfortably."""

    @classmethod
    def for_tool(cls, cup_length_m: float, cup_radius_m: float = 0.02) -> "PlannerConfig":
        """The defaults with a suction cup of this length (flange to contact) and radius, metres."""
        return cls(kinematics=replace(KinematicsConfig(), tool_offset_m=cup_length_m),
                   collision=replace(CollisionConfig(), tool_radius_m=cup_radius_m + 0.005,
                                     tool_clearance_m=min(CollisionConfig().tool_clearance_m, cup_length_m / 3)))


@dataclass(frozen=True)
class SceneBox:
    """A box in the scene as perception reports it."""

    id: int
    """Identifier the packing policy uses."""
    world_T_box: np.ndarray
    """4x4 pose of the box centre with its local axes."""
    size_m: np.ndarray
    """``(3,)`` detected extents along the local axes, metres."""


@dataclass(frozen=True)
class PickPlacePlan:
    """A collision-checked pick and place that starts and ends at rest."""

    segments: tuple[Segment, ...]
    """The chain, in execution order."""
    world_T_tool_pick: np.ndarray
    """TCP pose (4x4) at the grasp."""
    world_T_tool_place: np.ndarray
    """TCP pose (4x4) at the release."""
    world_T_box_placed: np.ndarray
    """Pose (4x4) of the box centre when released."""
    grasp: Grasp = field(repr=False)
    """The grasp the plan holds the box with."""

    @property
    def duration_s(self) -> float:
        """Simulated execution time of the whole chain, seconds."""
        return float(sum(seg.duration_s for seg in self.segments))

    def sample(self, rate_hz: float) -> SampledTrajectory:
        """The chain as ``(T, 6)`` joint arrays on a ``rate_hz`` grid."""
        return sample(list(self.segments), rate_hz)


@dataclass(frozen=True)
class PlanFailure:
    """No plan; ``reason`` says what failed and where."""

    reason: str


class MotionPlanner:
    """Plans pick-and-place chains for a UR5e in one cell; build once, plan many times."""

    def __init__(self, layout: CellLayout = CellLayout(), config: PlannerConfig = PlannerConfig()):
        self.layout, self.config = layout, config
        world_T_base = np.asarray(layout.world_T_base, dtype=float)
        self.kin = Ur5eKinematics(config.kinematics)
        self.checker = CollisionChecker(self.kin, world_T_base, config.collision)
        self.segments = SegmentPlanner(config.trajectory)
        self.base_T_world = np.linalg.inv(world_T_base)
        self._static = layout.obstacles()

    def plan_pick_place(self, boxes: list[SceneBox], box_id: int, state: int, side: int,
                        min_corner_m, extent_m, q_start: np.ndarray) -> PickPlacePlan | PlanFailure:
        """Plan moving box ``box_id`` from the scene into its slot in packing state ``state``.

        ``side`` (+-1) picks the face along the state's vertical axis; ``min_corner_m`` and ``extent_m``
        (3,) give the slot in the container frame; ``q_start`` (6,) is where the arm rests now. Tries the
        tool's four turns about the grasp axis, then up to ``ik_branches`` IK branches at the pick, then
        both half turns at the place, and returns the first collision-free chain; on failure the reason is
        the first candidate's, with the number of others that failed too.
        """
        target = next((b for b in boxes if b.id == box_id), None)
        if target is None:
            return PlanFailure(f"box {box_id} not in scene")
        q_start = np.asarray(q_start, dtype=float)
        if q_start.shape != (6,) or not self.kin.within_limits(q_start):
            return PlanFailure(f"start configuration {np.round(q_start, 3).tolist()} is outside the joint limits")
        grasp = plan_grasp(target.world_T_box, target.size_m, state, side, self.config.grasp)
        if isinstance(grasp, GraspFailure):
            return PlanFailure(f"no grasp: {grasp.reason}")
        margin = self.config.grasp.size_margin_m
        others = [Obstacle(f"box {b.id}", b.world_T_box, np.asarray(b.size_m) + margin)
                  for b in boxes if b.id != box_id]
        scene = _Scene(self._static + others, Obstacle(f"box {box_id}", target.world_T_box, grasp.size_m),
                       self.config.transfer_clearance_m + np.linalg.norm(grasp.size_m) / 2)
        failures: list[PlanFailure] = []
        for yaw in GRASP_YAWS:
            turned = _turned(grasp, yaw)
            base_T_pick = self.base_T_world @ turned.world_T_tool
            for q_pick in self.kin.ik_all(base_T_pick, q_start)[:self.config.ik_branches]:
                result = self._plan_candidate(turned, q_pick, scene, min_corner_m, extent_m, q_start)
                if isinstance(result, PickPlacePlan):
                    return result
                failures.append(result)
        if not failures:
            return PlanFailure(f"no IK for the pick pose: {self.kin.ik(base_T_pick, q_start).reason}")
        others_failed = f"; {len(failures) - 1} other grasp candidates failed too" if len(failures) > 1 else ""
        return PlanFailure(failures[0].reason + others_failed)

    def _plan_candidate(self, grasp: Grasp, q_pick: np.ndarray, scene: "_Scene", min_corner_m, extent_m,
                        q_start: np.ndarray) -> PickPlacePlan | PlanFailure:
        """The chain for one grasp and one IK branch at the pick, checked motion by motion."""
        approach = self.config.approach_distance_m
        world_T_pick = grasp.world_T_tool
        world_T_pregrasp = world_T_pick.copy()
        world_T_pregrasp[:3, 3] -= world_T_pick[:3, 2] * approach
        pick_clear_z = scene.clear_z_near(world_T_pick[:2, 3], self.config.transfer_clearance_m)
        world_T_hover = _raised(world_T_pregrasp, max(0.0, pick_clear_z - world_T_pregrasp[2, 3]))
        q_hover = self.kin.ik(self.base_T_world @ world_T_hover, q_pick)
        if isinstance(q_hover, IkFailure):
            return PlanFailure(f"no IK for the pose above the pick: {q_hover.reason}")
        chain: list[_Motion] = []
        failure = (self._free_move(chain, "approach", q_start, q_hover, scene, False)
                   or self._add_lines(chain, scene, [("approach", world_T_pregrasp, False, False),
                                                     ("descend", world_T_pick, False, True)]))
        if failure is not None:
            return failure
        rise = max(approach, pick_clear_z - _bottom_z(scene.target.world_T_box, grasp.size_m))
        failure = self._add_lines(chain, scene, [("lift", _raised(world_T_pick, approach), True, True),
                                                 ("raise", _raised(world_T_pick, rise), True, False)], grasp)
        if failure is not None:
            return failure
        q_lifted = chain[-1].q_end
        first_failure = None
        for world_T_box_placed, world_T_place, q_preplace in self._placements(grasp, min_corner_m, extent_m,
                                                                              scene, q_lifted):
            place_chain = list(chain)
            placed = Obstacle(scene.target.name + " (placed)", world_T_box_placed, grasp.size_m)
            place_clear_z = scene.clear_z_near(world_T_place[:2, 3], self.config.transfer_clearance_m)
            retreat = max(self.config.retreat_distance_m, place_clear_z - world_T_place[2, 3])
            failure = (self._free_move(place_chain, "transfer", q_lifted, q_preplace, scene, True, grasp)
                       or self._add_lines(place_chain, scene, [
                           ("lower", _raised(world_T_place, approach), True, False),
                           ("place", world_T_place, True, True)], grasp)
                       or self._add_lines(place_chain, scene, [("retreat", _raised(world_T_place, retreat), False,
                                                                False)], placed=placed))
            if failure is None:
                segments = self._timed_chain(place_chain, q_start)
                return PickPlacePlan(tuple(segments), world_T_pick, world_T_place, world_T_box_placed, grasp)
            first_failure = first_failure or failure
        return first_failure or PlanFailure(
            "no IK for place pose: neither half turn of the box is reachable above its slot")

    def _free_move(self, chain: list, name: str, q_a: np.ndarray, q_b: np.ndarray, scene: "_Scene",
                   holding: bool, grasp: Grasp | None = None) -> PlanFailure | None:
        """Append a joint line ``q_a -> q_b`` away from contact; where it collides, swing through a via pose
        instead: the start's TCP pose turned about the base axis halfway to the goal's bearing, at
        ``via_radius_m`` from the axis and ``via_heights_m`` above the higher end (first one that is free)."""
        failure = self._check(chain, _Motion(name, q_a, q_b, holding, False), scene, grasp)
        if failure is None:
            return None
        base_T_a, base_T_b = self.kin.fk(q_a), self.kin.fk(q_b)
        bearing_a, bearing_b = (np.arctan2(T[1, 3], T[0, 3]) for T in (base_T_a, base_T_b))
        turn = (bearing_b - bearing_a + np.pi) % (2 * np.pi) - np.pi
        for dz in self.config.via_heights_m:
            for half_turn in (turn / 2, turn / 2 - np.sign(turn) * np.pi):
                c, s = np.cos(half_turn), np.sin(half_turn)
                base_T_via = np.eye(4)
                base_T_via[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ base_T_a[:3, :3]
                bearing = bearing_a + half_turn
                base_T_via[:3, 3] = (self.config.via_radius_m * np.cos(bearing), self.config.via_radius_m * np.sin(bearing),
                                     max(base_T_a[2, 3], base_T_b[2, 3]) + dz)
                seed = q_a.copy()
                seed[0] += half_turn
                q_via = self.kin.ik(base_T_via, seed)
                if isinstance(q_via, IkFailure):
                    continue
                via = list(chain)
                if (self._check(via, _Motion(name, q_a, q_via, holding, False), scene, grasp) is None
                        and self._check(via, _Motion(name, q_via, q_b, holding, False), scene, grasp) is None):
                    chain[:] = via
                    return None
        return failure

    def _check(self, chain: list, motion: "_Motion", scene: "_Scene", grasp: Grasp | None,
               placed: Obstacle | None = None) -> PlanFailure | None:
        """Collision-check ``motion`` and append it to ``chain`` when free.

        Before the grasp the target box is an obstacle like any other; while held it moves with the
        tool (and may leave its supports during lift and reach them during place); after release it
        is an obstacle at its placed pose.
        """
        if not np.array_equal(motion.q_start, motion.q_end):
            held = (grasp.tool_T_box, grasp.size_m) if motion.holding else None
            obstacles = scene.obstacles if held else scene.obstacles + [placed or scene.target]
            ignore = {"lift": 0.0, "place": 1.0}.get(motion.name)  # leaving / reaching the supports
            contact = self.checker.check_line(motion.q_start, motion.q_end, obstacles, held, ignore)
            if contact is not None:
                return PlanFailure(f"collision of {contact.parts[0]} with {contact.parts[1]} at "
                                   f"{contact.fraction:.2f} of a motion ({motion.name})")
        chain.append(motion)
        return None

    def _add_lines(self, chain: list, scene: "_Scene", lines: list, grasp: Grasp | None = None,
                   placed: Obstacle | None = None) -> PlanFailure | None:
        """Append straight TCP lines ``(name, world_T_goal, holding, slow)`` to ``chain``, checked.

        A line whose goal the TCP already holds (a zero-length lift or lower) is left out.
        """
        for name, world_T_goal, holding, slow in lines:
            q = chain[-1].q_end
            base_T_goal = self.base_T_world @ world_T_goal
            if np.linalg.norm(self.kin.fk(q)[:3, 3] - base_T_goal[:3, 3]) < 1e-6:
                continue
            tolerance = self.config.line_tolerance_m if slow else self.config.free_line_tolerance_m
            waypoints = line_waypoints(self.kin, q, base_T_goal, tolerance)
            if isinstance(waypoints, IkFailure):
                return PlanFailure(f"no IK for {name} line: {waypoints.reason}")
            for q_next in waypoints:
                failure = self._check(chain, _Motion(name, q, q_next, holding, slow), scene, grasp, placed)
                if failure is not None:
                    return failure
                q = q_next
        return None

    def _placements(self, grasp: Grasp, min_corner_m, extent_m, scene: "_Scene", q_lifted: np.ndarray):
        """The two half-turn placements ``(world_T_box_placed, world_T_place, q_preplace)`` with IK above
        the slot, the one whose pre-place joints are nearer the lifted arm first."""
        found = []
        for world_T_box_placed in placed_box_poses(grasp, self.layout.world_T_container, min_corner_m,
                                                   extent_m, self.config.grasp):
            world_T_place = place_tool_pose(grasp, world_T_box_placed)
            clear_z = scene.clear_z_near(world_T_place[:2, 3], 0.0)
            hover = max(self.config.approach_distance_m, clear_z - _bottom_z(world_T_box_placed, grasp.size_m))
            q_preplace = self.kin.ik(self.base_T_world @ _raised(world_T_place, hover), q_lifted)
            if not isinstance(q_preplace, IkFailure):
                found.append((float(np.linalg.norm(q_preplace - q_lifted)), world_T_box_placed, world_T_place,
                              q_preplace))
        return [f[1:] for f in sorted(found, key=lambda f: f[0])]

    def _timed_chain(self, chain: list, q_start: np.ndarray) -> list[Segment]:
        """Ruckig segments along the checked motions, with the two vacuum dwells inserted."""
        segments, q = [], q_start
        for motion in chain:
            if segments and motion.holding != segments[-1].holding:
                dwell_name, dwell_s = (("grasp", self.config.grasp_dwell_s) if motion.holding
                                       else ("release", self.config.release_dwell_s))
                segments.append(self.segments.dwell(dwell_name, q, dwell_s, motion.holding))
            segments.append(self.segments.segment(motion.name, q, motion.q_end, motion.holding, motion.slow))
            q = motion.q_end
        return segments


GRASP_YAWS = (0.0, np.pi / 2, -np.pi / 2, np.pi)
"""Turns of the tool about the grasp axis tried in order: suction holds the same at any turn, and another
turn puts the wrist elsewhere."""


@dataclass(frozen=True)
class _Motion:
    """A checked joint line of the chain, before timing."""

    name: str
    q_start: np.ndarray
    q_end: np.ndarray
    holding: bool
    slow: bool


@dataclass(frozen=True)
class _Scene:
    """What one plan is checked against, and how high a held box must pass over it."""

    obstacles: list[Obstacle]
    """The cell and the other boxes (with the size margin)."""
    target: Obstacle
    """The box to pick, where it lies."""
    reach_m: float
    """Horizontal distance from the TCP within which an obstacle counts as under the held box, metres."""

    def clear_z_near(self, xy: np.ndarray, extra_m: float) -> float:
        """Height above the top of every obstacle within ``reach_m`` of ``xy`` (2,) horizontally, plus the
        transfer clearance and ``extra_m``: where a held box or the tool passes over them, world z."""
        tops = [_top_z(ob.world_T_box, ob.size_m) for ob in self.obstacles + [self.target]
                if _horizontal_gap(ob, xy) < self.reach_m]
        return max(tops) + extra_m


def _horizontal_gap(ob: Obstacle, xy: np.ndarray) -> float:
    """Horizontal distance from ``xy`` (2,) to an obstacle's world-axis bounding box, metres."""
    half = (np.abs(ob.world_T_box[:3, :3]) @ (np.asarray(ob.size_m) / 2.0))[:2]
    return float(np.linalg.norm(np.maximum(np.abs(xy - ob.world_T_box[:2, 3]) - half, 0.0)))


def _turned(grasp: Grasp, yaw: float) -> Grasp:
    """The same grasp with the tool turned by ``yaw`` about its z-axis (the grasp axis)."""
    if yaw == 0.0:
        return grasp
    c, s = np.cos(yaw), np.sin(yaw)
    tool_T_turned = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
    return replace(grasp, world_T_tool=grasp.world_T_tool @ tool_T_turned,
                   tool_T_box=tool_T_turned.T @ grasp.tool_T_box)


def _raised(world_T: np.ndarray, dz: float) -> np.ndarray:
    """``world_T`` translated by ``dz`` metres along world z."""
    out = world_T.copy()
    out[2, 3] += dz
    return out


def _corners_z(world_T_box: np.ndarray, size_m) -> np.ndarray:
    """World heights of a box's 8 corners, ``(8,)``."""
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1)  # (3, 8)
    return world_T_box[2, 3] + world_T_box[2, :3] @ (signs * (np.asarray(size_m)[:, None] / 2.0))


def _top_z(world_T_box: np.ndarray, size_m) -> float:
    """Highest point of a box in the world, metres."""
    return float(_corners_z(world_T_box, size_m).max())


def _bottom_z(world_T_box: np.ndarray, size_m) -> float:
    """Lowest point of a box in the world, metres."""
    return float(_corners_z(world_T_box, size_m).min())
