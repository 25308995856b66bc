"""Pick-and-place planning benchmark over random, reachable pick/place pairs in the default cell.

Each trial draws a scene on the source table (``cell.py``): a target box and up to ``--clutter`` other
boxes, each resting on one of its faces with a random yaw, not overlapping; a packing state whose
grasped face does not face down; and a slot on the container floor that fits the box in that state.
Pairs whose pick or place pose has no IK solution are redrawn, so the success rate measures collision
and path failures, not reach. Every plan starts from the cell's home configuration.

    python -m tapnet_motion.bench --picks 200 --seed 0 --out out/motion_bench.json

Writes JSON ``{"summary": {...}, "failures": {reason: count}}``; placement errors come later, from
executing the plans in the simulator.
"""
from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path

import numpy as np

from .cell import CellLayout
from .grasp import GraspFailure, container_axes, place_tool_pose, placed_box_poses, plan_grasp
from .kinematics import IkFailure
from .planner import MotionPlanner, PlanFailure, SceneBox

SIZE_RANGE_M = (0.06, 0.16)
"""Box extents are drawn uniformly from this range, metres."""
_AXIS_UP = (np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], float),  # local X up
            np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float),  # local Y up
            np.eye(3))                                          # local Z up


def random_scene(rng: np.random.Generator, layout: CellLayout, clutter: int) -> list[SceneBox]:
    """Boxes resting on the table with random faces down and yaws; the first one is the target."""
    boxes: list[SceneBox] = []
    (x0, y0), (x1, y1) = layout.table_min_xy, layout.table_max_xy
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
        world_T_box[:3, :3], world_T_box[:3, 3] = world_R_box, (xy[0], xy[1], size[up] / 2)
        boxes.append(SceneBox(len(boxes), world_T_box, size))
        if len(boxes) == clutter + 1:
            break
    return boxes


def random_task(rng: np.random.Generator, planner: MotionPlanner, boxes: list[SceneBox]):
    """A packing state, side and slot for the target, or None when its pick or place has no IK."""
    target, layout = boxes[0], planner.layout
    state, side = int(rng.integers(6)), int(rng.choice([-1, 1]))
    if target.world_T_box[2, container_axes(state)[2]] * side < -0.5:
        side = -side  # that face lies on the table: grasp the opposite one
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


def run(picks: int, seed: int, clutter: int = 3) -> dict:
    """Plan ``picks`` random reachable pick-and-places; return the summary and failure counts."""
    rng = np.random.default_rng(seed)
    planner = MotionPlanner()
    q_home = np.array(planner.layout.home_q)
    plan_ms, cycle_s, failures, drawn = [], [], Counter(), 0
    while len(plan_ms) < picks:
        drawn += 1
        boxes = random_scene(rng, planner.layout, clutter)
        task = random_task(rng, planner, boxes)
        if task is None:
            continue
        state, side, min_corner, extent = task
        t0 = time.perf_counter()
        result = planner.plan_pick_place(boxes, 0, state, side, min_corner, extent, q_home)
        plan_ms.append((time.perf_counter() - t0) * 1e3)
        if isinstance(result, PlanFailure):
            failures[_reason_kind(result.reason)] += 1
        else:
            cycle_s.append(result.duration_s)
    summary = {
        "picks": picks,
        "pairs_drawn": drawn,
        "success_rate": len(cycle_s) / picks,
        "plan_ms_median": float(np.median(plan_ms)),
        "plan_ms_p90": float(np.percentile(plan_ms, 90)),
        "cycle_s_median": float(np.median(cycle_s)) if cycle_s else None,
        "collisions": sum(n for reason, n in failures.items() if reason.startswith("collision")),
    }
    return {"summary": summary, "failures": dict(failures.most_common())}


def _reason_kind(reason: str) -> str:
    """A failure reason without its time stamp, so equal kinds are counted together."""
    return reason.split(" at t=")[0] + (" (" + reason.rsplit("(", 1)[1] if " at t=" in reason else "")


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point: ``--picks K --seed S --out FILE``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--picks", type=int, default=100, help="pick-and-place pairs to plan")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the scenes")
    parser.add_argument("--clutter", type=int, default=3, help="other boxes on the table")
    parser.add_argument("--out", type=Path, required=True, help="JSON file to write")
    args = parser.parse_args(argv)
    report = run(args.picks, args.seed, args.clutter)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    print(json.dumps(report["summary"]))


if __name__ == "__main__":
    main()
