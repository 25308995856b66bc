"""Pick and place of one box in a packing state: grasp, IK, a chain of rest-to-rest segments, collision check.

The chain, each segment starting and ending at rest:

    approach   start -> above the pre-grasp pose at the transfer clearance, then straight down to it;
               the pre-grasp pose is ``approach_distance_m`` out along the grasped face's normal
    descend    straight TCP line onto the face                                     (slow)
    grasp      dwell while the vacuum builds
    lift       straight up by ``approach_distance_m``                              (slow)
    raise      straight up until the held box clears every obstacle's top
    transfer   joint line to above the slot, at the same clearance
    lower      straight down to ``approach_distance_m`` above the slot
    place      straight down into the slot                                         (slow)
    release    dwell while the vacuum vents
    retreat    straight up by ``retreat_distance_m``

Straight TCP lines are joint lines, split where they stray from the line (``linear.py``). Every motion
is checked for collisions of the arm, the tool and (while held) the box against the table, the container
and the other boxes; the held box may leave and reach its supports. Poses are 4x4 in the world frame
(``cell.py``), joints ``(6,)`` radians, times seconds from the start of the plan.
"""
from __future__ import annotations

from dataclasses import dataclass, field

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
        self.kin = Ur5eKinematics(config.kinematics)
        self.checker = CollisionChecker(self.kin, layout.world_T_base, config.collision)
        self.segments = SegmentPlanner(config.trajectory)
        self.base_T_world = np.linalg.inv(layout.world_T_base)

    def plan_pick_place(self, boxes: list[SceneBox], box_id: int, state: int, side: int,
                        min_corner_m, extent_m, q_start: np.ndarray) -> PickPlacePlan | PlanFailure:
        """Plan moving box ``box_id`` from the scene into its slot in packing state ``state``.

        ``side`` (+-1) picks the face along the state's vertical axis; ``min_corner_m`` and ``extent_m``
        (3,) give the slot in the container frame; ``q_start`` (6,) is where the arm rests now.
        """
        target = next((b for b in boxes if b.id == box_id), None)
        if target is None:
            return PlanFailure(f"box {box_id} not in scene")
        grasp = plan_grasp(target.world_T_box, target.size_m, state, side, self.config.grasp)
        if isinstance(grasp, GraspFailure):
            return PlanFailure(f"no grasp: {grasp.reason}")
        margin = self.config.grasp.size_margin_m
        others = [Obstacle(f"box {b.id}", b.world_T_box, np.asarray(b.size_m) + margin)
                  for b in boxes if b.id != box_id]
        obstacles = self.layout.obstacles() + others
        clear_z = max(_top_z(ob.world_T_box, ob.size_m) for ob in obstacles) + self.config.transfer_clearance_m

        approach = self.config.approach_distance_m
        world_T_pick = grasp.world_T_tool
        world_T_pregrasp = world_T_pick.copy()
        world_T_pregrasp[:3, 3] -= world_T_pick[:3, 2] * approach
        rise = max(approach, clear_z - _bottom_z(target.world_T_box, grasp.size_m))

        world_T_hover = _raised(world_T_pregrasp, max(0.0, clear_z - world_T_pregrasp[2, 3]))
        q_hover = self.kin.ik(self.base_T_world @ world_T_hover, q_start)
        if isinstance(q_hover, IkFailure):
            return PlanFailure(f"no IK for the pose above the pick: {q_hover.reason}")
        chain = [("approach", [q_hover], False, False)]
        failure = self._add_lines(chain, [("approach", world_T_pregrasp, False, False),
                                          ("descend", world_T_pick, False, True),
                                          ("lift", _raised(world_T_pick, approach), True, True),
                                          ("raise", _raised(world_T_pick, rise), True, False)])
        if failure is not None:
            return failure
        placement = self._best_placement(grasp, min_corner_m, extent_m, clear_z, chain[-1][1][-1])
        if isinstance(placement, PlanFailure):
            return placement
        world_T_box_placed, world_T_place, q_hover = placement
        chain.append(("transfer", [q_hover], True, False))
        failure = self._add_lines(chain, [("lower", _raised(world_T_place, approach), True, False),
                                          ("place", world_T_place, True, True),
                                          ("retreat", _raised(world_T_place, self.config.retreat_distance_m),
                                           False, False)])
        if failure is not None:
            return failure

        target_obstacle = Obstacle(f"box {box_id}", target.world_T_box, grasp.size_m)
        placed = Obstacle(f"box {box_id} (placed)", world_T_box_placed, grasp.size_m)
        segments = self._timed_chain(chain, q_start)
        failure = self._first_collision(segments, obstacles, target_obstacle, placed, grasp)
        if failure is not None:
            return failure
        return PickPlacePlan(tuple(segments), world_T_pick, world_T_place, world_T_box_placed, grasp)

    def _add_lines(self, chain: list, lines: list) -> PlanFailure | None:
        """Append straight TCP lines ``(name, world_T_goal, holding, slow)`` to ``chain`` in order.

        A line whose goal the TCP already holds (a zero-length lift or lower) is left out.
        """
        for name, world_T_goal, holding, slow in lines:
            q = chain[-1][1][-1]
            base_T_goal = self.base_T_world @ world_T_goal
            if np.linalg.norm(self.kin.fk(q)[:3, 3] - base_T_goal[:3, 3]) < 1e-6:
                continue
            tolerance = self.config.line_tolerance_m if slow else self.config.free_line_tolerance_m
            waypoints = line_waypoints(self.kin, q, base_T_goal, tolerance)
            if isinstance(waypoints, IkFailure):
                return PlanFailure(f"no IK for {name} line: {waypoints.reason}")
            chain.append((name, waypoints, holding, slow))
        return None

    def _best_placement(self, grasp: Grasp, min_corner_m, extent_m, clear_z: float, q_lifted: np.ndarray):
        """Of the two half-turn placements, the one whose pre-place IK is nearest the lifted arm."""
        best = None
        for world_T_box_placed in placed_box_poses(grasp, self.layout.world_T_container, min_corner_m,
                                                   extent_m, self.config.grasp):
            world_T_place = place_tool_pose(grasp, world_T_box_placed)
            hover = max(self.config.approach_distance_m, clear_z - _bottom_z(world_T_box_placed, grasp.size_m))
            world_T_preplace = _raised(world_T_place, hover)
            q_preplace = self.kin.ik(self.base_T_world @ world_T_preplace, q_lifted)
            if isinstance(q_preplace, IkFailure):
                continue
            distance = float(np.linalg.norm(q_preplace - q_lifted))
            if best is None or distance < best[0]:
                best = (distance, world_T_box_placed, world_T_place, q_preplace)
        if best is None:
            return PlanFailure("no IK for place pose: neither half turn of the box is reachable above its slot")
        return best[1:]

    def _timed_chain(self, chain, q_start: np.ndarray) -> list[Segment]:
        """Ruckig segments through each part's waypoints, with the two vacuum dwells inserted."""
        segments, q = [], q_start
        for name, waypoints, holding, slow in chain:
            if segments and holding != segments[-1].holding:
                dwell_name, dwell_s = (("grasp", self.config.grasp_dwell_s) if holding
                                       else ("release", self.config.release_dwell_s))
                segments.append(self.segments.dwell(dwell_name, q, dwell_s, holding))
            for q_next in waypoints:
                segments.append(self.segments.segment(name, q, q_next, holding, slow))
                q = q_next
        return segments

    def _first_collision(self, segments: list[Segment], obstacles: list[Obstacle], target: Obstacle,
                         placed: Obstacle, grasp: Grasp) -> PlanFailure | None:
        """Check every motion along its joint line; name the parts and the time of the first contact.

        Before the grasp the target box is an obstacle like any other; while held it moves with the
        tool (and may leave its supports during lift and reach them during place); after release it
        is an obstacle at its placed pose.
        """
        t0, released = 0.0, False
        for seg in segments:
            released = released or seg.name == "release"
            held = (grasp.tool_T_box, grasp.size_m) if seg.holding else None
            scene = obstacles if held else obstacles + [placed if released else target]
            if not np.array_equal(seg.q_start, seg.q_end):
                ignore = {"lift": 0.0, "place": 1.0}.get(seg.name)  # leaving / reaching the supports
                contact = self.checker.check_line(seg.q_start, seg.q_end, scene, held, ignore)
                if contact is not None:
                    t = t0 + _time_at_fraction(seg, contact.fraction)
                    return PlanFailure(f"collision of {contact.parts[0]} with {contact.parts[1]} "
                                       f"at t={t:.2f} s ({seg.name})")
            t0 += seg.duration_s
        return None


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


def _time_at_fraction(seg: Segment, fraction: float) -> float:
    """Segment-local time at which the phase-synchronised motion has covered ``fraction`` of its line."""
    dq = seg.q_end - seg.q_start
    dof = int(np.argmax(np.abs(dq)))
    t = seg.trajectory.get_first_time_at_position(dof, float(seg.q_start[dof] + fraction * dq[dof]))
    return seg.duration_s * fraction if t is None else float(t)
