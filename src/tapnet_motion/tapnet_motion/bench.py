"""Pick-and-place benchmark: plans executed on the simulated UR5e, or planning alone with ``--no-sim``.

Simulated (the default): each scene drops 20 RAND boxes casually into the source area of the simulator's
cell (``tapnet_sim``) and lets them settle. The planner's scene is the simulator's ground truth (box
poses and sizes), its cell ``CellLayout(**motion_layout_params(config))``. A pick takes a box whose top
face is free (rays from above hit it first) from that face, keeps the face up and packs the box into
the container at the deepest-bottom-left spot of the container's height map, in the better of the two
90-degree turns. The plan's joint trajectory is executed on the simulated arm, the suction cup switched
on and off at its dwells, and physics run with the arm still until no box moves; the box's resting pose is
compared with the planned one.
Each pick starts where the last one left the arm and reads the scene only once no box moves any more
(``_wait_for_rest``). A scene ends when the container or the pickable boxes run out. Boxes at rest may
sleep (Bullet's deactivation, woken by anything moving near them), which makes a physics step 2 to 3
times cheaper on average; every control tick is still stepped.

``--no-sim``: planning only, in the same cell, from its home pose, over random scenes of up to
``--clutter`` boxes resting on the source area with random faces down and yaws; the first is grasped from
its top face, in a random one of the two packing states that keep it up, into a random slot on the
container floor. Pairs whose pick or place pose has no IK solution are redrawn.

    tapnet-motion-bench --picks 200 --seed 0 --out out/motion_bench.json [--no-sim]

Writes JSON ``{"summary": {...}, "failures": {reason: count}}``, in simulation with ``"picks": [...]``, one
record a pick: its scene, box, packing state, outcome (success, infeasible, no plan, collision, not held,
beyond tolerance), the planner's reason or the collisions (parts, the plan segment each began in, time,
deepest penetration) and the placement error. A pick is *feasible* unless the planner
proves that no chain of its pattern exists (``PlanFailure.infeasible``): the face cannot be grasped, no
IK solution or only colliding ones at a key pose (pick, place, the safe levels above them) on every
branch and tool turn, or another box lies over the target so that it cannot rise straight up. The cell
then asks the policy for another pair, as the paper's precedence graph would have ruled the pair out.
``infeasible`` counts those picks and ``success_rate_feasible`` is the success rate over the others:
the figure the issue's 99 % applies to. ``plan_ms_*`` is wall time; ``plan_cpu_ms_*`` the planning
thread's CPU time, which is what the wall time would be on an idle core (this machine is shared).
"""
from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path

import numpy as np
from scipy.ndimage import maximum_filter
from tqdm import tqdm

from .cell import CellLayout
from .grasp import GraspFailure, container_axes, place_tool_pose, placed_box_poses, plan_grasp
from .kinematics import IkFailure
from .planner import MotionPlanner, PickPlacePlan, PlanFailure, PlannerConfig, SceneBox

SCENE_BOXES = 20
"""Boxes dropped into the source area per simulated scene."""
UNIT_M = 0.004
"""Grid unit of the container height map, metres (the simulator's default scale)."""
GAP_UNITS = 1
"""Free grid units kept around every placed box and along the walls: the placed boxes' real poses and
the held box's swing stay clear of their neighbours."""
TOLERANCE_MM, TOLERANCE_DEG = 2.0, 1.0
"""A placement succeeds when the box rests within this of its planned pose."""
LIFT_OFF_M = 1e-3
"""A held-box contact present when the vacuum seals and never deeper than this (m) is the box leaving the
boxes it rested on or against, not a collision."""
MAX_TILT_COS = np.cos(np.radians(30.0))
"""Boxes whose upward face tilts more than 30 degrees from level are not picked."""
REST_CHECK_S = 0.2
"""Before a pick reads the scene, physics runs this long at the control rate with the arm holding still ..."""
REST_MOVE_M, REST_TURN_RAD = 2e-4, 1e-3
"""... and the boxes count as at rest when none moved or turned more than this meanwhile (m, rad)."""
REST_ROUNDS = 25
"""Most such checks before a pick reads the scene anyway (5 s of simulated time)."""
SLEEP_MOTION = 4e-6
"""A box may sleep once ``|v|^2 + |w|^2`` (m^2/s^2 and rad^2/s^2) stayed below this for Bullet's two
seconds: 2 mm/s, the settle's speed. Bullet's own 0.05 (0.22 m/s) lets a box that slides or tips slowly
fall asleep where it has not come to rest, and ``_wait_for_rest`` would take it for resting."""
SAMPLE_HZ = 100.0
"""Rate the plan is sampled at for the simulator, which interpolates linearly between samples."""
SUPPORT_FRACTION = 0.6
"""A DBL slot above the container floor needs this share of its footprint's cells within ``SUPPORT_TOL_M``
of its resting height, the centre cell among them and some in each quadrant about the centre cell (its
row and column left out), so the centre of mass lies well inside the support's hull: the box rests on its support instead of tipping."""
SUPPORT_TOL_M = 0.0015
"""Cells this close below a slot's resting height count as supporting it, metres: supports in opposite
quadrants differ by no more, so the box settles within about half a degree of level."""
SLOT_TRIAL_S = 1.0
"""A slot is tried in physics for this long (``rests_in_slot``), seconds: a tipping stack has moved
centimetres by then."""
SLOT_TRIALS, SLOT_SPACING_M = 6, 0.01
"""Most slots tried in physics for one box, and how far apart (m, along any axis) the tried ones are."""
SLOT_NUDGE_M = 0.005
"""A slot's box must rest let go this far off the slot's centre too (``rests_in_slot``), metres: less than
the clearance between packed boxes (the grid gap and the size margins)."""
SIZE_RANGE_M = (0.06, 0.16)
"""``--no-sim``: box extents are drawn uniformly from this range, metres."""
_AXIS_UP = (np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], float),  # local X up
            np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float),  # local Y up
            np.eye(3))                                          # local Z up


# ---- planning only -------------------------------------------------------------------------------------
def random_scene(rng: np.random.Generator, layout: CellLayout, clutter: int) -> list[SceneBox]:
    """Boxes resting on the source area with random faces down and yaws; the first one is the target."""
    boxes: list[SceneBox] = []
    (x0, y0), (x1, y1) = layout.source_min_xy, layout.source_max_xy
    for _ in range(50 * (clutter + 1)):
        size = rng.uniform(*SIZE_RANGE_M, 3)
        up = int(rng.integers(3))
        yaw = rng.uniform(-np.pi, np.pi)
        world_R_box = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]) @ _AXIS_UP[up]
        radius = np.linalg.norm(size[[i for i in range(3) if i != up]]) / 2
        xy = rng.uniform([x0 + radius, y0 + radius], [x1 - radius, y1 - radius])
        if any(np.linalg.norm(xy - b.world_T_box[:2, 3]) < radius + np.linalg.norm(b.size_m) / 2 for b in boxes):
            continue
        world_T_box = np.eye(4)
        world_T_box[:3, :3] = world_R_box
        world_T_box[:3, 3] = (xy[0], xy[1], layout.table_top_z_m + size[up] / 2)
        boxes.append(SceneBox(len(boxes), world_T_box, size))
        if len(boxes) == clutter + 1:
            break
    return boxes


def random_task(rng: np.random.Generator, planner: MotionPlanner, boxes: list[SceneBox]):
    """A top-face packing state, side and slot for the target, or None when its pick or place has no IK."""
    target, layout = boxes[0], planner.layout
    axis, side = _upward_face(target.world_T_box)
    state = 2 * axis + int(rng.integers(2))
    grasp = plan_grasp(target.world_T_box, target.size_m, state, side, planner.config.grasp)
    if isinstance(grasp, GraspFailure):
        return None
    extent = grasp.size_m[list(container_axes(state))]
    room = np.array(layout.container_size_m[:2]) - extent[:2]
    if np.any(room < 0):
        return None
    min_corner = np.append(rng.uniform(0, room), 0.0)
    q_home = np.array(layout.home_q)
    world_T_place = place_tool_pose(grasp, placed_box_poses(grasp, layout.world_T_container, min_corner, extent)[0])
    for world_T_tool in (grasp.world_T_tool, world_T_place):
        if isinstance(planner.kin.ik(planner.base_T_world @ world_T_tool, q_home), IkFailure):
            return None
    return state, side, min_corner, extent


def timed_plan(planner: MotionPlanner, *args) -> tuple[PickPlacePlan | PlanFailure, float, float]:
    """``planner.plan_pick_place(*args)`` with its wall and thread CPU time, milliseconds."""
    wall, cpu = time.perf_counter(), time.thread_time()
    result = planner.plan_pick_place(*args)
    return result, (time.perf_counter() - wall) * 1e3, (time.thread_time() - cpu) * 1e3


def run_planning(picks: int, seed: int, clutter: int = 3) -> dict:
    """Plan ``picks`` random reachable pick-and-places from home; the summary and failure counts."""
    rng = np.random.default_rng(seed)
    planner = MotionPlanner()
    q_home = np.array(planner.layout.home_q)
    plan_ms, cpu_ms, cycle_s, failures, drawn, infeasible = [], [], [], Counter(), 0, 0
    while len(plan_ms) < picks:
        drawn += 1
        boxes = random_scene(rng, planner.layout, clutter)
        task = random_task(rng, planner, boxes)
        if task is None:
            continue
        state, side, min_corner, extent = task
        result, wall, cpu = timed_plan(planner, boxes, 0, state, side, min_corner, extent, q_home)
        plan_ms.append(wall)
        cpu_ms.append(cpu)
        if isinstance(result, PlanFailure):
            failures[_reason_kind(result.reason)] += 1
            infeasible += result.infeasible
        else:
            cycle_s.append(result.duration_s)
    summary = {"mode": "planning only", "picks": picks, "pairs_drawn": drawn,
               "success_rate": len(cycle_s) / picks, "infeasible": infeasible,
               "success_rate_feasible": len(cycle_s) / max(picks - infeasible, 1),
               **_timing(plan_ms, cpu_ms, cycle_s),
               "collisions": sum(n for reason, n in failures.items() if reason.startswith("collision"))}
    return {"summary": summary, "failures": dict(failures.most_common())}


# ---- executed in the simulator ---------------------------------------------------------------------------
class ContainerMap:
    """Height map of the container in grid units, from the boxes resting in it, for a DBL placement."""

    def __init__(self, layout: CellLayout):
        self.layout = layout
        self.cells = np.round(np.asarray(layout.container_size_m) / UNIT_M).astype(int)  # (x, y, z) units

    def heights(self, boxes: list[SceneBox]) -> np.ndarray:
        """``(X, Y)`` top height (m above the inner floor) of every cell, from ``boxes`` (those in the
        container): the highest of each box's top surface at the cell's corners, spread ``GAP_UNITS`` cells
        around. A tilted box's top is the slope it is, not the flat top of its bounding box, so a slot on
        it fails the support test instead of the placed box sliding down it (15 mm and 5 degrees seen)."""
        heights = np.zeros(self.cells[:2])
        origin = np.asarray(self.layout.container_min_corner)
        for box in boxes:
            half = np.abs(box.world_T_box[:3, :3]) @ (np.asarray(box.size_m) / 2)
            lo = np.floor((box.world_T_box[:3, 3] - half - origin) / UNIT_M).astype(int)[:2] - GAP_UNITS
            hi = np.ceil((box.world_T_box[:3, 3] + half - origin) / UNIT_M).astype(int)[:2] + GAP_UNITS
            lo, hi = np.maximum(lo, 0), np.minimum(hi, self.cells[:2])
            if np.any(hi <= lo):
                continue
            corners = np.stack(np.meshgrid(*(np.arange(a, b + 1) for a, b in zip(lo, hi)), indexing="ij"), -1)
            top = _top_z(box, origin[:2] + UNIT_M * corners) - origin[2]  # (nx + 1, ny + 1)
            cells = np.maximum.reduce([top[:-1, :-1], top[1:, :-1], top[:-1, 1:], top[1:, 1:]])
            region = heights[lo[0]:hi[0], lo[1]:hi[1]]
            np.maximum(region, maximum_filter(cells, size=2 * GAP_UNITS + 1, mode="nearest"), out=region)
        return heights

    def dbl_slots(self, heights: np.ndarray, footprint_units: np.ndarray, height_m: float) -> np.ndarray:
        """Slot min corners ``(n, 3)`` in metres (container frame) of a box with a ``footprint_units`` (2,)
        footprint, deepest-bottom-left first: among the windows where it rests stably (``SUPPORT_FRACTION``),
        the lowest resting height, then the largest y (the container's far side from the robot, so the arm
        never reaches over boxes already placed), then the smallest x; none where it fits nowhere below
        the rim."""
        fx, fy = int(footprint_units[0]) + 2 * GAP_UNITS, int(footprint_units[1]) + 2 * GAP_UNITS
        X, Y = heights.shape
        if fx > X or fy > Y:
            return np.zeros((0, 3))
        cells = np.lib.stride_tricks.sliding_window_view(heights, (fx, fy))  # (X - fx + 1, Y - fy + 1, fx, fy)
        rest = cells.max(axis=(2, 3))
        supported = cells >= rest[..., None, None] - SUPPORT_TOL_M
        cx, cy = fx // 2, fy // 2
        quadrants = [supported[:, :, xs, ys].any(axis=(2, 3)) for xs in (slice(0, cx), slice(cx + 1, fx))
                     for ys in (slice(0, cy), slice(cy + 1, fy))]
        stands = ((supported.mean(axis=(2, 3)) >= SUPPORT_FRACTION) & supported[:, :, cx, cy]
                  & np.logical_and.reduce(quadrants) & (rest + height_m <= self.layout.container_size_m[2]))
        xy = np.argwhere(stands)
        z = rest[stands]
        order = np.lexsort((xy[:, 0], -xy[:, 1], np.round(z, 9)))
        return np.column_stack([(xy[order] + GAP_UNITS) * UNIT_M, z[order]])


def _top_z(box: SceneBox, xy: np.ndarray) -> np.ndarray:
    """World z (shape of ``xy[..., 0]``) where vertical lines through the points ``xy`` (..., 2) leave
    ``box`` upwards; -inf where they miss it."""
    world_R_box, centre, half = box.world_T_box[:3, :3], box.world_T_box[:3, 3], np.asarray(box.size_m) / 2
    a = (np.concatenate([xy, np.zeros(xy.shape[:-1] + (1,))], -1) - centre) @ world_R_box  # box coordinates at z = 0
    b = world_R_box[2]  # their change per metre of z; a level axis by a tiny slope, whose bounds lie far out
    b = np.where(np.abs(b) < 1e-12, 1e-12, b)
    bounds = np.sort(np.stack([(-half - a) / b, (half - a) / b]), axis=0)  # (2, ..., 3)
    top, bottom = bounds[1].min(axis=-1), bounds[0].max(axis=-1)
    return np.where(top >= bottom, top, -np.inf)


def _upward_face(world_T_box: np.ndarray) -> tuple[int, int]:
    """Local axis nearest world z and the side (+-1) of the face on it that looks up."""
    axis = int(np.argmax(np.abs(world_T_box[2, :3])))
    return axis, int(np.sign(world_T_box[2, axis]))


def _pick_task(rng, planner: MotionPlanner, cell, container_map: ContainerMap, skipped: set):
    """A random pickable box and a DBL slot it rests in: ``(box id, truth, state, side, min_corner_m,
    extent_m)`` or None.

    The slots of both turns are tried lowest first (``dbl_slots``; at one height the randomly first turn
    first), each in physics (``rests_in_slot``), at most ``SLOT_TRIALS`` of them ``SLOT_SPACING_M`` apart.
    """
    scene, config = cell.scene, cell.config
    packed = set(scene.container_contents()[0])
    truth = [SceneBox(b.box_id, b.world_T_box, b.size_m) for b in scene.boxes()]
    heights = container_map.heights([truth[i] for i in packed])
    candidates = []
    for box in truth:
        radial = float(np.hypot(*box.world_T_box[:2, 3]))
        axis, side = _upward_face(box.world_T_box)
        if (box.id in packed or box.id in skipped or abs(box.world_T_box[2, axis]) < MAX_TILT_COS
                or not config.robot.min_reach_m <= radial <= config.robot.max_reach_m
                or box.world_T_box[2, 3] < config.table.top_z_m or not scene.top_is_free(box.id)):
            continue
        candidates.append((box, axis, side))
    for k in rng.permutation(len(candidates)):
        box, axis, side = candidates[k]
        slots = []
        for turn in rng.permutation(2):
            state = 2 * axis + int(turn)
            extent = (np.asarray(box.size_m) + planner.config.grasp.size_margin_m)[list(container_axes(state))]
            slots += [(slot[2], len(slots), state, slot, extent)
                      for slot in container_map.dbl_slots(heights, np.ceil(extent[:2] / UNIT_M), float(extent[2]))]
        tried = []
        for _, _, state, slot, extent in sorted(slots, key=lambda c: c[:2]):
            if len(tried) == SLOT_TRIALS:
                break
            if any(np.abs(slot - other).max() < SLOT_SPACING_M for other in tried):
                continue
            tried.append(slot)
            if rests_in_slot(cell, planner, box, state, side, slot, extent, packed):
                return box.id, truth, state, side, slot, extent
        skipped.add(box.id)
    return None


def rests_in_slot(cell, planner: MotionPlanner, box: SceneBox, state: int, side: int, min_corner_m, extent_m,
                  packed: set) -> bool:
    """Whether ``box``, let go in its slot where a plan would release it, comes to rest there
    (``TOLERANCE_MM``, ``TOLERANCE_DEG``) within ``SLOT_TRIAL_S`` without moving a packed box as far, and
    does so too when let go ``SLOT_NUDGE_M`` off to either side along both horizontal axes.

    Physics trials, undone afterwards: the height map's support rule sees only the top surface under the
    slot, not whether the boxes below take the new load; a stack whose centre of mass ends up beyond its
    own support tips (7 of the 8 placements beyond tolerance in 200 picks). The nudged trials keep a
    margin: a stack that stands only at the exact spot tipped under the real release's small push (the
    next slot 8 mm over had failed its trial). The bench packs only where the packing itself stands, so
    its figures are about the motion. A box the planner cannot grasp so counts as resting: the planner
    reports why.
    """
    grasp = plan_grasp(box.world_T_box, box.size_m, state, side, planner.config.grasp)
    if isinstance(grasp, GraspFailure):
        return True
    world_T_release = placed_box_poses(grasp, planner.layout.world_T_container, min_corner_m, extent_m,
                                       planner.config.grasp)[0]
    for offset in ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)):
        world_T_nudged = world_T_release.copy()
        world_T_nudged[:2, 3] += SLOT_NUDGE_M * np.array(offset)
        if not _rests_after_release(cell, box.id, world_T_nudged, packed, planner.config.grasp):
            return False
    return True


def _rests_after_release(cell, box_id: int, world_T_release: np.ndarray, packed: set, grasp_config) -> bool:
    """One trial of ``rests_in_slot``: box ``box_id`` let go at ``world_T_release``, physics run, undone."""
    import pybullet as p

    scene = cell.scene
    saved = p.saveState(physicsClientId=cell.client)
    try:
        before = {i: scene.world_T_box(i) for i in packed}
        scene.move_box(box_id, world_T_release)
        scene.step(SLOT_TRIAL_S)
        moves = [pose_error(scene.world_T_box(box_id), resting_pose(world_T_release, grasp_config))]
        moves += [pose_error(scene.world_T_box(i), world_T) for i, world_T in before.items()]
    finally:
        p.restoreState(saved, physicsClientId=cell.client)
        p.removeState(saved, physicsClientId=cell.client)
    return all(mm <= TOLERANCE_MM and deg <= TOLERANCE_DEG for mm, deg in moves)


def pick_and_place(cell, planner: MotionPlanner, boxes: list[SceneBox], box_id: int, state: int, side: int,
                   min_corner_m, extent_m):
    """Plan from where the simulated arm stands and, only when that succeeds, execute and wait for rest.

    Returns ``(plan or PlanFailure, planning wall ms, planning CPU ms, collisions, held)``; after a failure
    nothing has moved: the arm was never commanded and no physics was stepped. The wait after the place
    steps at the control rate (``_wait_for_rest``), not at the scene's coarser settle rate: switching
    Bullet's time step under boxes at rest jolts their contacts, and a placed box once slid 6 mm off
    its slot that way (with the same wait at the control rate it stayed within 0.5 mm).
    """
    plan, wall_ms, cpu_ms = timed_plan(planner, boxes, box_id, state, side, min_corner_m, extent_m, cell.robot.q())
    if isinstance(plan, PlanFailure):
        return plan, wall_ms, cpu_ms, [], False
    if not 0 <= box_id < len(cell.scene.box_bodies):
        return PlanFailure(f"box {box_id} is not in the simulated scene"), wall_ms, cpu_ms, [], False
    hit, held = _execute(cell, plan, cell.scene.box_bodies[box_id])
    _wait_for_rest(cell)
    return plan, wall_ms, cpu_ms, hit, held


def _execute(cell, plan: PickPlacePlan, target_body: int) -> tuple[list[dict], bool]:
    """Run the plan on the simulated arm, vacuum on at the grasp dwell and off at the release dwell.

    Returns the collisions reported (without the target's lift-off from its supports, ``LIFT_OFF_M``), each
    ``{"parts", "segment", "t_s", "penetration_mm"}`` with the plan's segment it began in, and whether
    the suction held the target box.
    """
    from tapnet_sim.robot import JointTrajectory  # the simulator only where the bench drives it

    traj = plan.sample(SAMPLE_HZ)
    names = [seg.name for seg in plan.segments]
    ends = np.cumsum([seg.duration_s for seg in plan.segments])
    t_grasp, t_release = ends[names.index("grasp")], ends[names.index("release")] - plan.segments[
        names.index("release")].duration_s
    collisions, held_target = [], False
    for t0, t1, phase in ((0.0, t_grasp, "to grasp"), (t_grasp, t_release, "holding"),
                          (t_release, ends[-1], "after release")):
        keep = (traj.t_s >= t0 - 1e-9) & (traj.t_s <= t1 + 1e-9)
        part = JointTrajectory(traj.t_s[keep] - traj.t_s[keep][0], traj.q[keep])
        if phase == "to grasp":
            report = cell.robot.execute(part, intended_body=target_body)
            held_target = cell.suction.activate() is not None and cell.suction.held_body == target_body
        elif phase == "holding":
            report = cell.robot.execute(part, held_body=cell.suction.held_body)
            cell.suction.deactivate()
        else:
            report = cell.robot.execute(part, intended_body=target_body)
        start = traj.t_s[keep][0]
        collisions += [{"parts": f"{c.what} with {c.other}",
                        "segment": names[min(int(np.searchsorted(ends, start + c.first_time_s)), len(names) - 1)],
                        "t_s": round(float(start + c.first_time_s), 3),
                        "penetration_mm": round(1e3 * c.max_penetration_m, 2)}
                       for c in report.collisions
                       if not (phase == "holding" and c.first_time_s == 0.0 and c.max_penetration_m < LIFT_OFF_M)]
    return collisions, held_target


def _let_resting_boxes_sleep(cell) -> None:
    """Let Bullet deactivate the boxes of ``cell`` while they and everything near them rest.

    A resting pile's contacts cost most of a physics step (about 0.7 of 0.75 ms with 20 boxes). Bullet puts
    an island of bodies to sleep after it has rested (``SLEEP_MOTION``) for two seconds and wakes it as soon
    as a moving body (the arm, the held box) comes near one of them, so nothing that the arm touches, or
    that a lifted box leaves unsupported, is frozen.
    """
    import pybullet as p

    for body in cell.scene.box_bodies:
        p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING, sleepThreshold=SLEEP_MOTION,
                         physicsClientId=cell.client)


def _wait_for_rest(cell) -> None:
    """Run physics at the control rate, arm holding still, until no box moves (``REST_MOVE_M``).

    The settle at the coarser settle rate can stop on an instant where a box passes its speed threshold
    while still rocking or sliding, and the finer control-rate step can move a box on; a plan made from
    those poses meets boxes elsewhere (5.7 mm and 1.6 degrees seen under a grasp).
    """
    scene = cell.scene
    before = [scene.world_T_box(i) for i in range(len(scene.box_bodies))]
    for _ in range(REST_ROUNDS):
        scene.step(REST_CHECK_S)
        after = [scene.world_T_box(i) for i in range(len(scene.box_bodies))]
        if all(mm <= 1e3 * REST_MOVE_M and deg <= np.degrees(REST_TURN_RAD)
               for mm, deg in (pose_error(a, b) for a, b in zip(after, before))):
            return
        before = after


def run_sim(picks: int, seed: int, first_scene: int = 0) -> dict:
    """Plan and execute ``picks`` pick-and-places in simulated scenes from scene ``first_scene`` on; the
    summary, failure counts and a record of every pick.

    Scene ``s`` draws everything (boxes, picks, turns) from its own generator, seeded ``(seed, s)``, and
    starts the arm at home, so any scene of a run replays alone: ``--first-scene s``.
    """
    from tapnet_sim.cell import Cell
    from tapnet_sim.cli import generate_sizes
    from tapnet_sim.config import SimConfig
    from tapnet_sim.workspace import motion_layout_params

    config = SimConfig()
    layout = CellLayout(**motion_layout_params(config))
    planner = MotionPlanner(layout, PlannerConfig.for_tool(config.robot.cup_length_m))
    container_map = ContainerMap(layout)
    plan_ms, cpu_ms, cycle_s, errors_mm, errors_deg, failures, records = [], [], [], [], [], Counter(), []
    attempts, successes, collisions, scenes, infeasible = 0, 0, 0, first_scene, 0
    progress = tqdm(total=picks, desc="picks", unit="pick")
    while attempts < picks:
        rng = np.random.default_rng([seed, scenes])
        scenes += 1
        with Cell(config, prefer_egl=False) as cell:
            cell.scene.add_boxes_stacked(generate_sizes("rand", SCENE_BOXES, rng), rng)
            _let_resting_boxes_sleep(cell)
            skipped: set = set()
            while attempts < picks:
                _wait_for_rest(cell)
                task = _pick_task(rng, planner, cell, container_map, skipped)
                if task is None:
                    break
                box_id, truth, state, side, min_corner, extent = task
                attempts += 1
                progress.update()
                plan, wall, cpu, hit, held = pick_and_place(cell, planner, truth, box_id, state, side, min_corner,
                                                            extent)
                plan_ms.append(wall)
                cpu_ms.append(cpu)
                record = {"pick": attempts - 1, "scene": scenes - 1, "box": box_id, "state": state, "side": side,
                          "plan_ms": round(wall, 1)}
                records.append(record)
                if isinstance(plan, PlanFailure):
                    failures[("infeasible: " if plan.infeasible else "plan: ") + _reason_kind(plan.reason)] += 1
                    infeasible += plan.infeasible
                    skipped.add(box_id)
                    record.update(outcome="infeasible" if plan.infeasible else "no plan", reason=plan.reason)
                    continue
                cycle_s.append(plan.duration_s)
                collisions += len(hit)
                failures.update(f"execution: collision of {h['parts']} ({h['segment']})" for h in hit)
                if not held:
                    failures["execution: suction did not hold the box"] += 1
                error_mm, error_deg = placement_error(cell.scene.world_T_box(box_id), plan, planner)
                errors_mm.append(error_mm)
                errors_deg.append(error_deg)
                placed = error_mm <= TOLERANCE_MM and error_deg <= TOLERANCE_DEG
                record.update(outcome=("collision" if hit else "not held" if not held else
                                       "success" if placed else "beyond tolerance"),
                              collisions=hit, error_mm=round(error_mm, 2), error_deg=round(error_deg, 2),
                              cycle_s=round(plan.duration_s, 2))
                if hit or not held or not placed:
                    failures["execution: placed beyond tolerance"] += int(held and not hit)
                    skipped.add(box_id)
                else:
                    successes += 1
                progress.set_postfix(scene=scenes - 1, success=successes, infeasible=infeasible)
    progress.close()
    summary = {"mode": "executed in simulation", "picks": attempts, "scenes": scenes - first_scene,
               "success_rate": successes / max(attempts, 1),
               "plan_success_rate": len(cycle_s) / max(attempts, 1), "infeasible": infeasible,
               "success_rate_feasible": successes / max(attempts - infeasible, 1),
               "placement_err_mm_p95": _percentile(errors_mm, 95), "placement_err_mm_max": _max(errors_mm),
               "placement_err_deg_p95": _percentile(errors_deg, 95), "placement_err_deg_max": _max(errors_deg),
               **_timing(plan_ms, cpu_ms, cycle_s), "collisions": collisions,
               "picks_with_collisions": sum(bool(r.get("collisions")) for r in records)}
    return {"summary": summary, "failures": dict(failures.most_common()), "picks": records}


def placement_error(world_T_box: np.ndarray, plan: PickPlacePlan, planner: MotionPlanner) -> tuple[float, float]:
    """Distance (mm) and angle (deg) of the box's resting pose from the planned one."""
    return pose_error(world_T_box, resting_pose(plan.world_T_box_placed, planner.config.grasp))


def resting_pose(world_T_release: np.ndarray, grasp_config) -> np.ndarray:
    """Where a box released at ``world_T_release`` rests: a plan releases it above its support (half the
    size margin and the release clearance), and it drops by that."""
    world_T_rest = world_T_release.copy()
    world_T_rest[2, 3] -= grasp_config.size_margin_m / 2 + grasp_config.release_clearance_m
    return world_T_rest


def pose_error(world_T_a: np.ndarray, world_T_b: np.ndarray) -> tuple[float, float]:
    """Distance (mm) and angle (deg) between two poses."""
    distance_mm = 1e3 * float(np.linalg.norm(world_T_a[:3, 3] - world_T_b[:3, 3]))
    relative = world_T_b[:3, :3].T @ world_T_a[:3, :3]
    angle_deg = float(np.degrees(np.arccos(np.clip((np.trace(relative) - 1) / 2, -1.0, 1.0))))
    return distance_mm, angle_deg


def _timing(plan_ms: list, cpu_ms: list, cycle_s: list) -> dict:
    return {"plan_ms_median": _percentile(plan_ms, 50), "plan_ms_p90": _percentile(plan_ms, 90),
            "plan_cpu_ms_median": _percentile(cpu_ms, 50), "plan_cpu_ms_p90": _percentile(cpu_ms, 90),
            "cycle_s_median": _percentile(cycle_s, 50)}


def _percentile(values: list, q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def _max(values: list) -> float | None:
    return float(np.max(values)) if values else None


def _reason_kind(reason: str) -> str:
    """A failure reason without its time stamp, so equal kinds are counted together."""
    return reason.split(" at t=")[0] + (" (" + reason.rsplit("(", 1)[1] if " at t=" in reason else "")


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point: ``--picks K --seed S --out FILE [--no-sim]``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--picks", type=int, default=200, help="pick-and-place attempts")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the scenes")
    parser.add_argument("--first-scene", type=int, default=0,
                        help="in simulation: start at this scene (each scene replays alone)")
    parser.add_argument("--no-sim", action="store_true", help="plan only, over random uncluttered scenes")
    parser.add_argument("--clutter", type=int, default=3, help="--no-sim: other boxes on the source area")
    parser.add_argument("--out", type=Path, required=True, help="JSON file to write")
    args = parser.parse_args(argv)
    report = run_planning(args.picks, args.seed, args.clutter) if args.no_sim else run_sim(args.picks, args.seed,
                                                                                            args.first_scene)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    print(json.dumps(report["summary"]))


if __name__ == "__main__":
    main()
