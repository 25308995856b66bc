"""Pick and place of one box in a packing state: grasp, IK, a chain of rest-to-rest segments, collision check.

The chain, each segment starting and ending at rest, all on one IK branch (elbow up; shoulder and wrist
as found), so the arm never flips its configuration between segments:

    approach   joint line from the start to the safe level straight above the grasp
    descend    straight down to ``approach_distance_m`` above the face, then onto it      (last part slow)
    grasp      dwell while the vacuum builds
    lift       straight up by ``lift_off_m``, then on to ``approach_distance_m``           (slow)
               (where straight up collides beside the box: up and a little away from that side)
    raise      straight up to the safe level
    transfer   joint line to the safe level above the slot: at equal heights a swing of the shoulder pan
               and the last wrist; straight up first or through a via pose higher up where it collides
    lower      straight down to ``approach_distance_m`` above the slot
    place      straight down into the slot                                                (slow)
    release    dwell while the vacuum vents
    retreat    straight up to the safe level above the slot, so the next approach starts above everything

The safe level puts the held box's bottom ``transfer_clearance_m`` above the pile near the pick and above
the container's rim and contents near the slot, one height for both ends where the arm reaches it.
Before any collision check every key pose (pick, both safe levels, place) must have IK on the branch;
then the key poses alone are checked, then the motions. Over its first ``lift_off_m`` off the pile the
held box's contacts with what it touched at the pick (supports, neighbours, walls; never a box lying
over it) do not count; above that those count between detected sizes, without the size margins, as do
all along those within ``line_tolerance_m`` of the box's margins, so a box 2 mm from a neighbour rises
past it while one leaning on a wall is not dragged up it (it is lifted away from the wall, towards the
wider gap where something else is near); only a box wedged so that it cannot move away slides straight
up along what it touches where it lies, never more than ``slide_depth_m`` into it. A box that cannot
rise because another lies over it, leans over its top or lies on its tilted side is a movement block:
the pick is infeasible and the caller asks for another. An arm that starts within the size margin of
a box leaves it checked at detected sizes. While it is lowered towards the slot, what it will touch
there (walls, neighbours) counts between detected sizes, never more than ``slide_depth_m`` deep: a slot
with only the size margin to spare (the policy's clearance) has the margins touching all the way down.
While it goes down the last ``approach_distance_m`` into the slot those contacts do not count. The tool is
a cylinder to its tip; at the grasp and the release the tip meets the grasped face where it was detected, half the size
margin below the TCP, so nothing else may touch it. Straight TCP lines near contact are joint lines
split where they stray from the line (``linear.py``); the others are one joint line, split only where
it collides, so a lowering between open space has one stop and one along a wall a few. Poses are 4x4 in the world frame (``cell.py``), joints ``(6,)``
radians, times seconds from the start of the plan.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from .cell import CellLayout
from .collision import CollisionChecker, CollisionConfig, Obstacle, box_contact
from .grasp import Grasp, GraspConfig, GraspFailure, place_tool_pose, placed_box_poses, plan_grasp
from .kinematics import IkFailure, KinematicsConfig, Ur5eKinematics
from .linear import line_midpoint, line_waypoints
from .plan_scene import PlanScene, away_from, bottom_z, cleared_of, cup_side_trimmed
from .trajectory import SampledTrajectory, Segment, SegmentPlanner, TrajectoryConfig, sample


@dataclass(frozen=True)
class PlannerConfig:
    """The pick-and-place motion and the configs of its parts."""

    approach_distance_m: float = 0.06
    """Pre-grasp stand-off from the grasped face along its normal, metres."""
    lift_off_m: float = 0.02
    """The first stretch of the lift (at most ``approach_distance_m``), along which the held box's contacts at
    the pick (its supports and neighbours, not a box over it) do not count, metres; above it they count
    between detected sizes."""
    transfer_clearance_m: float = 0.08
    """At the safe levels the held box's lowest corner is this far above the obstacles' tops near it, metres."""
    lift_clearance_m: float = 0.03
    """At the safe level above the pick the held box's lowest corner is this far above the obstacles beside
    it, metres: low enough for the arm to reach above a high pile; the transfer from there is checked."""
    lift_margin_m: float = 0.03
    """Obstacles whose footprint comes this close to the target's count as beside it, metres."""
    retreat_distance_m: float = 0.08
    """Straight-up retreat after release, metres."""
    line_tolerance_m: float = 0.002
    """Allowed TCP deviation from the straight lines near contact (descend, lift, place), metres."""
    lift_escapes_m: tuple[float, ...] = (0.001, 0.002, 0.005, 0.01, 0.02, 0.04)
    """Where the straight lift collides, lift-offs that also move this far away from what the box
    touched beside it at the pick are tried, metres."""
    escape_gap_floor_m: float = 0.0005
    """The escape's direction weighs each side by one over its gap to the box at detected sizes, the gap
    taken as at least this, metres (a side it touches counts as this near)."""
    slide_depth_m: float = 0.001
    """Above the lift-off the held box may stay in a contact it had where it lay (a wall or neighbour it
    leans on, at detected sizes) while it overlaps it by no more than this, metres: the bench's
    ``LIFT_OFF_M``, the depth to which such a contact is the box leaving its neighbours."""
    support_normal_z: float = 0.25
    """A box touching the target whose contact normal (from the target out) rises at least this much lies
    in part on the target (``PlanScene.resting_on``): where every lift fails, it is a movement block."""
    line_splits: int = 4
    """Most halvings of a straight line away from contact (raise, lower, retreat) where its joint line
    collides: up to 16 pieces, within about 1/256 of the single joint line's deviation from the TCP line."""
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
    """Elbow-up IK branches (shoulder and wrist) tried per tool turn, nearest the start first."""
    via_heights_m: tuple[float, ...] = (0.05, 0.1, 0.2)
    """A free move that collides is retried through a via pose this much above its higher end, metres."""
    via_radius_m: float = 0.5
    """Distance of that via pose's TCP from the base axis, metres: out where the arm is stretched comfortably."""

    @classmethod
    def for_tool(cls, cup_length_m: float, cup_radius_m: float = 0.02) -> "PlannerConfig":
        """The defaults with a suction cup of this length (flange to contact) and radius, metres."""
        return cls(kinematics=replace(KinematicsConfig(), tool_offset_m=cup_length_m),
                   collision=replace(CollisionConfig(), tool_radius_m=cup_radius_m + 0.005))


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
    infeasible: bool = False
    """No chain of this pattern exists, whatever the path: the face cannot be grasped, or every grasp
    candidate failed at a key pose itself (no IK, or the arm colliding there) or in lifting the box
    straight up out of the pile (another box lies over it: a movement block, paper sec. 3.1). The caller
    should ask for another pick rather than retry this one."""
    movement_block: bool = False
    """The held box rising straight up met a box lying over the target. The held box's path up is the
    same for every grasp candidate (fixed on the TCP, whose line it is), so one candidate that meets the
    block proves the pick infeasible, whatever the others met first."""
    motion: str = "pick"
    """The motion of the chain where it failed (``approach`` ... ``retreat``; ``pick``, ``above the pick``,
    ``place`` and ``above the slot`` for those key poses themselves; a grasp that does not exist fails at
    ``pick``). Of several grasp candidates, the first that came past the pick names it, else the first."""

    @property
    def at_pick(self) -> bool:
        """It failed before the box leaves the source, so it fails whatever slot it is sent to: another
        container does not help it."""
        return self.motion in PICK_MOTIONS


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
                        min_corner_m, extent_m, q_start: np.ndarray,
                        packed: Sequence[Obstacle] = ()) -> PickPlacePlan | PlanFailure:
        """Plan moving box ``box_id`` from the scene into its slot in packing state ``state``.

        ``side`` (+-1) picks the face along the state's vertical axis; ``min_corner_m`` and ``extent_m``
        (3,) give the slot in the container frame; ``q_start`` (6,) is where the arm rests now; ``packed``
        are the boxes already in the container (``CellLayout.packed_obstacles``), fixed like its walls: the
        arm coming out of the container on a joint line once swept two of them out. Tries the
        tool's four turns about the grasp axis, and for each up to ``ik_branches`` elbow-up IK branches
        (nearest the start first), the whole chain on one branch; a branch without IK at every key pose is
        dropped before any collision check. Returns the first collision-free chain; on failure the reason
        is the first candidate's, with the number of others that failed too.
        """
        q_start = np.asarray(q_start, dtype=float)
        if q_start.shape != (6,) or not self.kin.within_limits(q_start):
            return PlanFailure(f"start configuration {np.round(q_start, 3).tolist()} is outside the joint limits",
                               motion="approach")
        taken = self._target_grasp(boxes, box_id, state, side)
        if isinstance(taken, PlanFailure):
            return taken
        target, grasp = taken
        scene = self._scene(boxes, target, grasp, packed)
        leaving = self._leaving(scene, q_start)
        failures: list[PlanFailure] = []
        ik_failures: list[PlanFailure] = []
        arm_blocked: dict = {}  # (key pose, q[:5]) -> failure of an arm link there, whatever the last wrist
        for yaw in GRASP_YAWS:
            turned = _turned(grasp, yaw)
            keys = self._key_poses(turned, scene, min_corner_m, extent_m)
            for q_pick in self._pick_branches(self.base_T_world @ turned.world_T_tool, q_start):
                branch = self.kin.branch(q_pick)
                candidate = self._key_joints(keys, branch, q_pick)
                if isinstance(candidate, PlanFailure):
                    ik_failures.append(candidate)
                    continue
                result = self._plan_candidate(turned, candidate, scene, leaving, q_start, arm_blocked)
                if isinstance(result, PickPlacePlan):
                    return result
                failures.append(result)
        infeasible = all(f.infeasible for f in failures)
        blocks = [f for f in failures if f.movement_block]
        failures = blocks + [f for f in failures if not f.movement_block] or ik_failures
        if not failures:
            return self._no_pick_ik(grasp, q_start)
        others_failed = f"; {len(failures) - 1} other grasp candidates failed too" if len(failures) > 1 else ""
        past_pick = next((f for f in failures if not f.at_pick), failures[0])
        return PlanFailure(failures[0].reason + others_failed, infeasible=infeasible or bool(blocks),
                           movement_block=bool(blocks), motion=past_pick.motion)

    def pick_failure(self, boxes: list[SceneBox], box_id: int, axis: int, side: int,
                     q_start: np.ndarray) -> PlanFailure | None:
        """Why the arm cannot even take box ``box_id`` by its face along local ``axis`` on ``side`` (+-1)
        where it lies, or None when it can: a grasp of that face exists and, for one of the tool's turns, an
        elbow-up IK branch puts the arm there free of the scene (``plan_pick_place``'s first test of a
        candidate; the lift, the transfer and the place are not checked).

        A face the arm cannot take is the same for every slot, so the cell asks this before it asks the
        policy: a policy that knows only the boxes' geometry would otherwise choose grasps from beyond the
        arm's reach (a face looking away from it at the far side of the source area) or into the walls
        around the source one after another, each costing a plan.
        """
        taken = self._target_grasp(boxes, box_id, 2 * axis, side)  # a state with that axis vertical
        if isinstance(taken, PlanFailure):
            return taken
        target, grasp = taken
        scene, q_start = self._scene(boxes, target, grasp), np.asarray(q_start, dtype=float)
        first = None
        for yaw in GRASP_YAWS:
            turned = _turned(grasp, yaw)
            for q_pick in self._pick_branches(self.base_T_world @ turned.world_T_tool, q_start):
                failure = self._check([], [_Motion("pick", q_pick, q_pick, False, False)], scene, turned, pose=True)
                if failure is None:
                    return None
                first = first or failure
        return self._no_pick_ik(grasp, q_start) if first is None else replace(first, infeasible=True)

    def _target_grasp(self, boxes: list[SceneBox], box_id: int, state: int,
                      side: int) -> "tuple[SceneBox, Grasp] | PlanFailure":
        """Box ``box_id`` of ``boxes`` and its grasp for packing ``state`` by ``side``, or why there is none."""
        target = next((b for b in boxes if b.id == box_id), None)
        if target is None:
            return PlanFailure(f"box {box_id} not in scene")
        grasp = plan_grasp(target.world_T_box, target.size_m, state, side, self.config.grasp)
        if isinstance(grasp, GraspFailure):
            return PlanFailure(f"no grasp: {grasp.reason}", infeasible=True)
        return target, grasp

    def _no_pick_ik(self, grasp: Grasp, q_start: np.ndarray) -> PlanFailure:
        """The failure of a grasp none of whose tool turns has an elbow-up IK branch at the pick."""
        reason = self.kin.ik(self.base_T_world @ grasp.world_T_tool, q_start).reason
        return PlanFailure(f"no IK for the pick pose: {reason}", infeasible=True)

    def _scene(self, boxes: list[SceneBox], target: SceneBox, grasp: Grasp,
               packed: Sequence[Obstacle] = ()) -> "PlanScene":
        """The obstacles around ``target`` taken by ``grasp``: the cell's and the other boxes at the size
        margin (and at detected sizes), each cut back clear of the target beyond the margins where perception
        put it more than ``slide_depth_m`` into it (``cleared_of``), with those the target nearly touches
        marked near."""
        margin = self.config.grasp.size_margin_m
        name = f"box {target.id}"
        target_detected = Obstacle(name, target.world_T_box, np.asarray(target.size_m, dtype=float))
        gap = margin + self.config.line_tolerance_m
        others = [cleared_of(Obstacle(f"box {b.id}", b.world_T_box, np.asarray(b.size_m, dtype=float)), target_detected,
                             self.config.slide_depth_m, gap) for b in boxes if b.id != target.id]
        static = self._static + list(packed)
        scene = PlanScene(static + [Obstacle(ob.name, ob.world_T_box, ob.size_m + margin) for ob in others],
                          static + others,
                          Obstacle(name, target.world_T_box, grasp.size_m),
                          target_detected,
                          cup_side_trimmed(name, target.world_T_box, grasp, self.config.grasp),
                          self.config.transfer_clearance_m + np.linalg.norm(grasp.size_m) / 2)
        close = self.checker.touching(scene.target, scene.obstacles, self.config.line_tolerance_m)
        touched = self.checker.touching(scene.target, [ob for ob in scene.obstacles if ob.name in close])
        return replace(scene, near=close - touched - scene.over_target())

    def _pick_branches(self, base_T_pick: np.ndarray, q_start: np.ndarray) -> list[np.ndarray]:
        """Elbow-up IK solutions at the pick, one a branch, nearest the start first, at most ``ik_branches``."""
        seen, out = set(), []
        for q in self.kin.ik_all(base_T_pick, q_start):
            branch = self.kin.branch(q)
            if branch[1] > 0 and branch not in seen:
                seen.add(branch)
                out.append(q)
        return out[:self.config.ik_branches]

    def _key_poses(self, grasp: Grasp, scene: "PlanScene", min_corner_m, extent_m) -> "_KeyPoses":
        """The pick, the two half-turn places, and the TCP heights of the safe levels above them."""
        world_T_pick = grasp.world_T_tool
        clearance = self.config.transfer_clearance_m
        below_tcp = world_T_pick[2, 3] - bottom_z(scene.target.world_T_box, grasp.size_m)  # held box under TCP
        pick_z = scene.top_z_beside(self.config.lift_margin_m) + self.config.lift_clearance_m + below_tcp
        places = []
        for world_T_box_placed in placed_box_poses(grasp, self.layout.world_T_container, min_corner_m, extent_m,
                                                   self.config.grasp):
            world_T_place = place_tool_pose(grasp, world_T_box_placed)
            below = world_T_place[2, 3] - bottom_z(world_T_box_placed, grasp.size_m)
            rim = max(scene.clear_z_near(world_T_place[:2, 3], 0.0), self.layout.container_top_z)
            place_zs = (rim + clearance + below, rim + RIM_CLEARANCE_M + below)
            places.append((world_T_box_placed, world_T_place, place_zs))
        return _KeyPoses(world_T_pick, pick_z, places)

    def _key_joints(self, keys: "_KeyPoses", branch, q_pick: np.ndarray) -> "_Candidate | PlanFailure":
        """IK on ``branch`` at every key pose: pick, the safe level above it, above the place and the place.

        Both safe levels are raised to the higher of the two where the arm reaches that high, so the
        transfer between them is a level swing about the base; above a pile out of reach the pick's level
        comes down (to ``approach_distance_m`` at the least), and the transfer's check decides. The place's
        half turn whose joints are nearer the lifted arm comes first.
        """
        ik = lambda world_T, seed: self.kin.ik_branch(self.base_T_world @ world_T, branch, seed)
        best, failure, pick_tops = None, None, {}
        for world_T_box_placed, world_T_place, place_zs in keys.places:
            level = max(keys.pick_z, place_zs[0])
            if level not in pick_tops:
                pick_tops[level] = _first_ik(ik, keys.world_T_pick, (level,), q_pick)
                if isinstance(pick_tops[level], IkFailure):  # out of reach of a high pile: as high as it reaches
                    lowest = keys.world_T_pick[2, 3] + self.config.approach_distance_m
                    pick_tops[level] = _highest_ik(ik, keys.world_T_pick, lowest, keys.pick_z, q_pick)
            q_pick_top = pick_tops[level]
            if isinstance(q_pick_top, IkFailure):
                return PlanFailure(f"no IK above the pick on branch {branch}: {q_pick_top.reason}", motion="raise")
            q_place = ik(world_T_place, q_pick_top)
            if isinstance(q_place, IkFailure):
                failure = failure or PlanFailure(f"no IK for the place pose on branch {branch}: {q_place.reason}",
                                                 motion="place")
                continue
            q_place_top = _first_ik(ik, world_T_place, (level,) + place_zs, q_place)
            if isinstance(q_place_top, IkFailure):
                failure = failure or PlanFailure(f"no IK above the place on branch {branch}: {q_place_top.reason}",
                                                 motion="lower")
                continue
            cost = float(np.abs(q_place_top - q_pick_top).sum())
            if best is None or cost < best[0]:
                best = (cost, _Candidate(q_pick, q_pick_top, q_place_top, q_place, world_T_place, world_T_box_placed))
        return best[1] if best is not None else failure

    def _plan_candidate(self, grasp: Grasp, c: "_Candidate", scene: "PlanScene", leaving: "PlanScene",
                        q_start: np.ndarray, arm_blocked: dict) -> PickPlacePlan | PlanFailure:
        """The chain for one grasp on one IK branch, checked cheapest first: the key poses alone, then
        the motions in execution order; the approach out of ``q_start`` against ``leaving``
        (``_leaving``).

        The links before the last wrist do not move with it, so a key pose where one of them collides
        fails for every tool turn with the same first five joints: ``arm_blocked`` remembers those
        (``(pose name, rounded q[:5])`` to the failure) across the candidates of one plan.
        """
        held = (grasp.tool_T_box, grasp.size_m)
        placed = cup_side_trimmed(scene.target.name + " (placed)", c.world_T_box_placed, grasp, self.config.grasp)
        over = scene.over_target()
        picked_from = self.checker.held_contacts(c.q_pick, scene.obstacles, held) - over
        placed_on = self.checker.held_contacts(c.q_place, scene.obstacles, held)
        poses = [("pick", c.q_pick, False, frozenset()), ("place", c.q_place, True, placed_on),
                 ("above the slot", c.q_place_top, True, frozenset()),
                 ("above the pick", c.q_pick_top, True, frozenset())]
        keys = [(name, np.round(q[:5], 6).tobytes()) for name, q, _, _ in poses]
        known = next((arm_blocked[key] for key in keys if key in arm_blocked), None)
        if known is not None:
            return known
        for key, (name, q, holding, ignored) in zip(keys, poses):
            failure = self._check([], [_Motion(name, q, q, holding, False)], scene, grasp, ignored=ignored, pose=True)
            if failure is not None:
                failure = replace(failure, infeasible=True)
                if failure.reason.split(" with ")[0].removeprefix("collision of ") in UPSTREAM_OF_LAST_WRIST:
                    arm_blocked[key] = failure
                return failure
        approach = self.config.approach_distance_m
        world_T_pick, world_T_place = grasp.world_T_tool, c.world_T_place
        world_T_pick_top = self._world_fk(c.q_pick_top)
        world_T_place_top = self._world_fk(c.q_place_top)
        chain: list[_Motion] = []
        failure = (self._free_move(chain, "approach", q_start, c.q_pick_top, leaving, False)
                   or self._add_lines(chain, scene, [("descend", _raised(world_T_pick, approach), False, False),
                                                     ("descend", world_T_pick, False, True)])
                   or self._lift(chain, scene, grasp, world_T_pick_top, picked_from, over)
                   or self._free_move(chain, "transfer", chain[-1].q_end, c.q_place_top, scene, True, grasp)
                   or self._add_lines(chain, scene, [("lower", _raised(world_T_place, approach), True, False)], grasp,
                                      graze=placed_on, slide=placed_on)
                   or self._add_lines(chain, scene, [("place", world_T_place, True, True)], grasp, ignored=placed_on)
                   or self._add_lines(chain, scene, [("retreat", world_T_place_top, False, False)], placed=placed))
        if failure is not None:
            return failure
        segments = self._timed_chain(chain, q_start)
        return PickPlacePlan(tuple(segments), world_T_pick, world_T_place, c.world_T_box_placed, grasp)

    def _leaving(self, scene: "PlanScene", q_start: np.ndarray) -> "PlanScene":
        """The scene the approach out of ``q_start`` is checked against.

        An arm at rest within the size margin of a box (a box settled against it, or a pile grew next to
        where it waits) would find its own start in collision and never move. The boxes it touches
        there at enlarged sizes (the target's face under the cup among them) count at their detected
        sizes for the approach instead: it leaves without pushing into any of them.
        """
        at_start = np.array([q_start, q_start])
        every = scene.obstacles + [scene.under_cup]
        if self.checker.check_path(at_start, every) is None:
            return scene
        touched = {ob.name for ob in every if self.checker.check_path(at_start, [ob]) is not None}
        return replace(scene,
                       obstacles=[d if ob.name in touched else ob for ob, d in zip(scene.obstacles, scene.detected)],
                       under_cup=scene.target_detected if scene.under_cup.name in touched else scene.under_cup)

    def _lift(self, chain: list, scene: "PlanScene", grasp: Grasp, world_T_pick_top: np.ndarray,
              picked_from: frozenset[str], over: frozenset[str]) -> PlanFailure | None:
        """Append the lift off the pile and the rise to the safe level above the pick.

        First straight up: ``lift_off_m`` (contacts with ``picked_from`` not counting), on to
        ``approach_distance_m`` and the safe level (contacts with ``picked_from`` counting between detected
        sizes). Where that collides and the box touched something beside it at the pick (a wall or a
        neighbour it leans on) or the straight lift met something beside it (one a millimetre away, which
        the size margins and the line's tolerance reach), the lift-off also moves ``lift_escapes_m``
        horizontally away from those sides (the contacts at the pick behind the move and below the box do
        not count, those ahead of it count between detected sizes), and the box rises straight up from
        there to the safe level moved as far. Where that collides too, the box rises straight up
        sliding along what it touches where it lies (``slide_depth_m``): wedged between a wall and a
        neighbour it cannot move away from either. The failure reported is the straight lift's: a box
        lying over the target (met first or not, ``PlanScene.overhanging``), or, once every lift failed,
        one leaning over its top (``PlanScene.leaning_over``) makes it a movement block (infeasible).
        """
        failure = self._lift_or_escape(chain, scene, grasp, world_T_pick_top, picked_from, over)
        if failure is None or failure.movement_block:
            return failure
        slide = self.checker.touching(scene.target_detected, scene.detected) & picked_from
        if slide:
            trial = list(chain)
            lift_off = min(self.config.lift_off_m, self.config.approach_distance_m)
            if self._lift_lines(trial, scene, grasp, np.zeros(3), lift_off, world_T_pick_top, picked_from,
                                picked_from, frozenset(), slide) is None:
                chain[:] = trial
                return None
        return self._movement_block_after(failure, scene)

    def _movement_block_after(self, failure: PlanFailure, scene: "PlanScene") -> PlanFailure:
        """A lift's last failure (straight, escapes and slide all failed), marked infeasible where a box leans
        over the target's top (``PlanScene.leaning_over``) or lies in part on it (``PlanScene.resting_on``):
        a movement block, which the paper's precedence graph draws from the top views and the supports."""
        blocker = scene.leaning_over(self.config.slide_depth_m)
        relation = "leans over"
        if blocker is None:
            blocker = scene.resting_on(self.config.slide_depth_m, self.config.support_normal_z)
            relation = "rests on"
        if blocker is None:
            return failure
        return PlanFailure(f"{blocker} {relation} {scene.target.name} (movement block); the lift met "
                           f"{failure.reason.removeprefix('collision of ')}", infeasible=True, movement_block=True,
                           motion="lift")

    def _lift_or_escape(self, chain: list, scene: "PlanScene", grasp: Grasp, world_T_pick_top: np.ndarray,
                        picked_from: frozenset[str], over: frozenset[str]) -> PlanFailure | None:
        """``_lift``'s straight lift and its escapes, without sliding."""
        lift_off = min(self.config.lift_off_m, self.config.approach_distance_m)
        trial = list(chain)
        straight = _movement_blocked(self._lift_lines(trial, scene, grasp, np.zeros(3), lift_off, world_T_pick_top,
                                                      picked_from, picked_from, frozenset()), over)
        if straight is None:
            chain[:] = trial
            return None
        overhang = None if straight.movement_block else scene.overhanging(over, self.config.slide_depth_m)
        if overhang is not None:
            return PlanFailure(f"{overhang} lies over {scene.target.name} (movement block); the lift met "
                               f"{straight.reason.removeprefix('collision of ')} first", infeasible=True,
                               movement_block=True, motion="lift")
        hit = _held_box_hit(straight)  # a wall or neighbour closer than the margins and the line's tolerance
        beside = picked_from | ({hit} if hit else frozenset())
        sides = {ob.name: away_from(ob, scene.target.world_T_box[:3, 3])
                 for ob in scene.obstacles if ob.name in beside}
        # what the box leans on sideways, and what the lift met even where it lies lower (a wall's top edge)
        side_pushes = [(name, v) for name, v in sides.items()
                       if np.linalg.norm(v[:2]) > (1e-9 if name == hit else abs(v[2]))]
        if not side_pushes:
            return straight
        # each side pushes the harder the nearer it is at detected sizes: wedged between a wall and a
        # neighbour, the box moves towards the wider gap instead of along the two
        gaps = {ob.name: max(box_contact(scene.target_detected, ob)[0], self.config.escape_gap_floor_m)
                for ob in scene.detected if ob.name in sides}
        away = np.sum([v * [1.0, 1.0, 0.0] / np.linalg.norm(v[:2]) / gaps[name] for name, v in side_pushes], axis=0)
        if np.linalg.norm(away) < 1e-6:
            return straight
        away /= np.linalg.norm(away)
        behind = frozenset(name for name, v in sides.items()
                           if name in picked_from and v @ away >= -0.25 * np.linalg.norm(v))
        for escape in self.config.lift_escapes_m:
            trial = list(chain)
            if self._lift_lines(trial, scene, grasp, escape * away, lift_off, world_T_pick_top, behind,
                                picked_from, picked_from - behind) is None:
                chain[:] = trial
                return None
        return straight

    def _lift_lines(self, chain: list, scene: "PlanScene", grasp: Grasp, shift: np.ndarray, lift_off: float,
                    world_T_pick_top: np.ndarray, ignored: frozenset[str], graze: frozenset[str],
                    graze_off: frozenset[str], slide: frozenset[str] = frozenset()) -> PlanFailure | None:
        """The lift-off to ``lift_off`` above the pick moved by ``shift`` (3,), up to ``approach_distance_m``
        there, then the raise to ``world_T_pick_top`` moved by ``shift``; appended to ``chain`` when free.
        Along the lift-off the contacts with ``ignored`` do not count and those with ``graze_off`` count
        between detected sizes; above it those with ``graze`` count between detected sizes, those with
        ``slide`` among them only deeper than ``slide_depth_m``; those with ``PlanScene.near`` count
        between detected sizes all along."""
        graze, graze_off = graze | scene.near, graze_off | scene.near
        world_T_off = _raised(grasp.world_T_tool, lift_off)
        world_T_off[:3, 3] += shift
        world_T_up = _raised(world_T_off, self.config.approach_distance_m - lift_off)
        world_T_top = world_T_pick_top.copy()
        world_T_top[:3, 3] += shift
        return (self._add_lines(chain, scene, [("lift", world_T_off, True, True)], grasp, ignored=ignored,
                                graze=graze_off)
                or self._add_lines(chain, scene, [("lift", world_T_up, True, True),
                                                  ("raise", world_T_top, True, False)], grasp, graze=graze,
                                   slide=slide))

    def _world_fk(self, q: np.ndarray) -> np.ndarray:
        """World pose (4x4) of the TCP at ``q`` (6,)."""
        return np.asarray(self.layout.world_T_base, dtype=float) @ self.kin.fk(q)

    def _free_move(self, chain: list, name: str, q_a: np.ndarray, q_b: np.ndarray, scene: "PlanScene",
                   holding: bool, grasp: Grasp | None = None) -> PlanFailure | None:
        """Append a joint line ``q_a -> q_b`` away from contact; where it collides, go through via poses
        instead, for each of ``via_heights_m`` in turn: straight up from the start by that height, then on;
        through the start's TCP pose turned about the base axis halfway to the goal's bearing, at
        ``via_radius_m`` from the axis and that height above the higher end; through both (first one free);
        last, raised to the home shape at the start's bearing and at the goal's (``_folded``)."""
        failure = self._check(chain, [_Motion(name, q_a, q_b, holding, False)], scene, grasp)
        if failure is None:
            return None
        base_T_a, base_T_b = self.kin.fk(q_a), self.kin.fk(q_b)
        bearing_a, bearing_b = (np.arctan2(T[1, 3], T[0, 3]) for T in (base_T_a, base_T_b))
        turn = (bearing_b - bearing_a + np.pi) % (2 * np.pi) - np.pi
        for dz in self.config.via_heights_m:
            q_up = self.kin.ik(_raised(base_T_a, dz), q_a)
            ups = [] if isinstance(q_up, IkFailure) else [q_up]
            vias = [ups]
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
                if not isinstance(q_via, IkFailure):
                    vias += [[q_via], ups + [q_via]] if ups else [[q_via]]
            for points in vias:
                if points and self._through(chain, name, [q_a] + points + [q_b], scene, holding, grasp):
                    return None
        if self._through(chain, name, [q_a, self._folded(q_a), self._folded(q_b), q_b], scene, holding, grasp):
            return None
        return failure

    def _through(self, chain: list, name: str, path: list, scene: "PlanScene", holding: bool,
                 grasp: Grasp | None) -> bool:
        """Append the joint lines along ``path`` (joint vectors) to ``chain`` when they are free."""
        trial = list(chain)
        if self._check(trial, [_Motion(name, q0, q1, holding, False) for q0, q1 in zip(path, path[1:])],
                       scene, grasp) is None:
            chain[:] = trial
            return True
        return False

    def _folded(self, q: np.ndarray) -> np.ndarray:
        """``q`` with the shoulder lift, elbow and first wrist of the home pose: the arm raised to its home
        shape (upper arm up, forearm level) at the same bearing, the tool still pointing down. The last
        resort of a free move whose lines and vias all sweep the upper arm or forearm through a pile or a
        container wall."""
        folded = np.array(q, dtype=float)
        folded[1:4] = np.asarray(self.layout.home_q, dtype=float)[1:4]
        return folded

    def _check(self, chain: list, motions: "list[_Motion]", scene: "PlanScene", grasp: Grasp | None,
               placed: Obstacle | None = None, ignored: frozenset[str] = frozenset(),
               pose: bool = False, graze: frozenset[str] = frozenset()) -> PlanFailure | None:
        """Collision-check consecutive ``motions`` (one polyline, one batch) and append them to ``chain``
        when free; ``_first_contact`` says what counts. ``pose`` checks the first motion's end
        configuration alone and appends nothing."""
        motions = [m for m in motions if pose or not np.array_equal(m.q_start, m.q_end)]
        found = self._first_contact(motions, scene, grasp, placed, ignored, pose, graze)
        if found is not None:
            return found[1]
        if not pose:
            chain.extend(motions)
        return None

    def _first_contact(self, motions: "list[_Motion]", scene: "PlanScene", grasp: Grasp | None,
                       placed: Obstacle | None = None, ignored: frozenset[str] = frozenset(),
                       pose: bool = False, graze: frozenset[str] = frozenset(),
                       slide: frozenset[str] = frozenset()) -> "tuple[int, PlanFailure] | None":
        """The first collision along consecutive ``motions``: the index of the motion it lies in and the
        failure, or None when they are free.

        Before the grasp the target box is an obstacle like any other; while held it moves with the
        tool, and its contacts with the obstacles in ``ignored`` (those it lies on or against where a
        lift-off starts or a vertical place ends) do not count, and with those in ``graze`` (those it
        touched at the pick, above the lift-off) only the detected sizes count, the held box's too: the
        size margins alone would make it touch a neighbour until it rises past it. Of those, the ones in
        ``slide`` (some it touches where it lies, at detected sizes) count only where it pushes deeper
        into them than ``slide_depth_m``: it slides up along a wall or a neighbour it leans on, and is
        never pushed into one or dragged into a new contact. After release the box is an obstacle at its
        placed pose.
        """
        if not motions:
            return None
        held = (grasp.tool_T_box, grasp.size_m) if motions[0].holding else None
        obstacles = scene.obstacles if held else scene.obstacles + [placed or scene.under_cup]
        path = [motions[0].q_end] * 2 if pose else [motions[0].q_start] + [m.q_end for m in motions]
        contact = self.checker.check_path(np.array(path), obstacles, held, ignored=ignored | graze)
        if contact is None and held and graze:
            detected_held = (grasp.tool_T_box, grasp.size_m - self.config.grasp.size_margin_m)
            found = [self.checker.check_path(np.array(path), grazed, detected_held, depth_m=depth)
                     for names, depth in ((graze - slide, 0.0), (graze & slide, self.config.slide_depth_m))
                     if (grazed := [ob for ob in scene.detected if ob.name in names])]
            contact = min((c for c in found if c is not None), key=lambda c: c.fraction, default=None)
        if contact is None:
            return None
        index = min(int(contact.fraction * len(motions)), len(motions) - 1)
        where = "at the pose" if pose else f"at {contact.fraction:.2f} of a motion"
        parts = f"{contact.parts[0]} with {contact.parts[1]}"
        return index, PlanFailure(f"collision of {parts} {where} ({motions[index].name})", motion=motions[index].name)

    def _add_lines(self, chain: list, scene: "PlanScene", lines: list, grasp: Grasp | None = None,
                   placed: Obstacle | None = None, ignored: frozenset[str] = frozenset(),
                   graze: frozenset[str] = frozenset(), slide: frozenset[str] = frozenset()) -> PlanFailure | None:
        """Append straight TCP lines ``(name, world_T_goal, holding, slow)`` to ``chain``, checked together.

        Lines near contact (``slow``) follow the TCP line within ``line_tolerance_m`` (``linear.py``). The
        others start as one joint line each, one stop, the check covering the arc it sweeps; where a piece
        collides it is split at the TCP line's midpoint, at most ``line_splits`` times over, which brings
        it 4 times closer to the line each time: pieces only where a wall is near. A line whose goal the
        TCP already holds (a zero-length lift or lower) is left out. ``placed``, ``ignored``, ``graze`` and
        ``slide`` are ``_first_contact``'s.
        """
        motions, depths, q = [], [], chain[-1].q_end
        for name, world_T_goal, holding, slow in lines:
            base_T_goal = self.base_T_world @ world_T_goal
            if np.linalg.norm(self.kin.fk(q)[:3, 3] - base_T_goal[:3, 3]) < 1e-6:
                continue
            waypoints = line_waypoints(self.kin, q, base_T_goal, self.config.line_tolerance_m if slow else np.inf)
            if isinstance(waypoints, IkFailure):
                return PlanFailure(f"no IK for {name} line: {waypoints.reason}", motion=name)
            for q_next in waypoints:
                motions.append(_Motion(name, q, q_next, holding, slow))
                depths.append(None if slow else 0)
                q = q_next
        while True:
            found = self._first_contact(motions, scene, grasp, placed, ignored, graze=graze, slide=slide)
            if found is None:
                chain.extend(motions)
                return None
            i, failure = found
            if depths[i] is None or depths[i] >= self.config.line_splits:
                return failure
            m = motions[i]
            q_mid = line_midpoint(self.kin, m.q_start, m.q_end)
            if isinstance(q_mid, IkFailure):
                return failure
            motions[i:i + 1] = [replace(m, q_end=q_mid), replace(m, q_start=q_mid)]
            depths[i:i + 1] = [depths[i] + 1] * 2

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


UPSTREAM_OF_LAST_WRIST = frozenset({"shoulder_link_0", "upper_arm_link_0", "forearm_link_0", "wrist_1_link_0",
                                    "wrist_2_link_0"})
"""Collision parts that the last wrist joint does not move."""

RIM_CLEARANCE_M = 0.02
"""Fallback clearance of the held box over the container rim where the arm cannot reach the transfer
clearance above a far slot, metres."""

PICK_MOTIONS = frozenset({"approach", "descend", "pick", "above the pick", "lift", "raise"})
"""The motions before the box leaves the source (``PlanFailure.at_pick``)."""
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
class _KeyPoses:
    """World poses a pick and place passes through, before IK."""

    world_T_pick: np.ndarray
    """TCP at the grasp (4x4)."""
    pick_z: float
    """TCP height where the held box clears the pile near the pick, world z."""
    places: list
    """Per half turn: ``(world_T_box_placed, world_T_place, (TCP heights above the slot, preferred first))``."""


@dataclass(frozen=True)
class _Candidate:
    """Joints of the key poses on one IK branch, and the placement they serve."""

    q_pick: np.ndarray
    q_pick_top: np.ndarray
    q_place_top: np.ndarray
    q_place: np.ndarray
    world_T_place: np.ndarray
    world_T_box_placed: np.ndarray


def _movement_blocked(failure: PlanFailure | None, over: frozenset[str]) -> PlanFailure | None:
    """A failure of the straight lift out of the pile, marked infeasible where the held box met a box of
    ``over``, one lying over the target (a movement block), which no other path avoids."""
    if _held_box_hit(failure) in over:
        return replace(failure, infeasible=True, movement_block=True)
    return failure


def _held_box_hit(failure: PlanFailure | None) -> str | None:
    """The obstacle a failure's held box collided with, or None where it was another part or no failure."""
    if failure is None or not failure.reason.startswith("collision of held box with "):
        return None
    return failure.reason.removeprefix("collision of held box with ").split(" at ")[0]


def _first_ik(ik, world_T: np.ndarray, heights: tuple[float, ...], seed: np.ndarray):
    """IK of ``world_T`` moved up to the first reachable TCP height (world z) of ``heights``; or the last failure."""
    result = None
    for z in heights:
        raised = _raised(world_T, max(0.0, z - world_T[2, 3]))
        result = ik(raised, seed)
        if not isinstance(result, IkFailure):
            return result
    return result


def _highest_ik(ik, world_T: np.ndarray, low_z: float, high_z: float, seed: np.ndarray, tolerance_m: float = 0.005):
    """IK of ``world_T`` moved up to the highest reachable TCP height (world z) in ``[low_z, high_z]``,
    within ``tolerance_m`` (bisection: along a vertical line the arm reaches one interval of heights);
    or the failure at ``low_z``. Above a pile out of reach every centimetre up is clearance the transfer
    needs (the held box grazed a neighbour's top by millimetres from a level halfway up)."""
    best = _first_ik(ik, world_T, (high_z,), seed)
    if not isinstance(best, IkFailure):
        return best
    best = _first_ik(ik, world_T, (low_z,), seed)
    while not isinstance(best, IkFailure) and high_z - low_z > tolerance_m:
        middle = (low_z + high_z) / 2.0
        q = _first_ik(ik, world_T, (middle,), best)
        if isinstance(q, IkFailure):
            high_z = middle
        else:
            low_z, best = middle, q
    return best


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
