"""`tapnet-pick-bench`: the GetNextPick round trip to the real policy node, as the cell orchestrator sees it.

    tapnet-pick-bench --requests K --seed S --out FILE [--boxes 20] [--policy tapnet++] [--target multi-last]

Starts the policy node (its own process, ``config/cell.yaml`` plus ``--policy``/``--target``) in a
loopback-only namespace and plays the rest of the cell around it from a real client: a latched source scene
of ``--boxes`` RAND boxes in the instance's axis-aligned source layout (precedence as truth-mode source
perception computes it), the latched cell state, then ``K`` timed ``GetNextPick`` calls. Each plan is packed
the way the orchestrator packs it (the box leaves the scene, its placement joins the cell state); a new
container opens when the open one takes no box, a new scene comes when the source is empty. The call on a new
scene goes out ``--scene-gap-ms`` after it is published (untimed): in the cell, the orchestrator asks only
once the scene has reached it, while the policy node converts it. Each plan is
checked: a box of the scene, an opened container, inside it, overlapping no earlier placement, its extent a
turn of the box's size with the policy's ``placement_clearance_m``. Writes JSON: round-trip, decision (the
node's own ``decision_ms``) and transport (round trip less decision: DDS, executors, message conversion)
milliseconds (p50, p95, max, mean) over the timed calls, statuses, invalid plans, the machine's load.
Issue target: round trip p95 <= 30 ms.

The round trip is timed by the client from ``call_async`` to the answer. ``--client-executor events`` (the
default) waits with rclpy's C++ ``EventsExecutor``; ``single`` with the Python ``SingleThreadedExecutor``,
whose ``spin_until_future_complete`` busy-loops (Jazzy rclpy 7.1: a few hundred wake-ups a call) and, on a
loaded 2-core machine, adds several milliseconds of its own to each call.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

import numpy as np

from ..decision import sizes_in_units
from ..files import write_json
from ..generators import generate, source_layout
from . import loopback, service_call
from .episode import stats_ms
from .launch_cell import REPO_CONFIG, node_argv, node_parameters

METRES_PER_UNIT = 0.004
"""Grid unit of config/cell.yaml's policy node."""
CONTAINER_SIZE = (100, 100, 100)
SOURCE_MIN_CORNER_M = np.array([-0.28, -0.75, 0.75])
"""World position of the source area's min corner on the table top: the default simulated cell's
(tapnet_sim.config: area centred at (0, -0.47), 0.56 m = 140 units a side, table top at 0.75 m)."""
TARGET_P95_MS = 30.0
STALE_WAIT_S = 0.002
"""Pause before asking again when the policy has not yet received the scene just published (not timed)."""
WARMUP_RESEND_S = 3.0
"""A warm-up call is asked again after this without a reply; a timed call is asked once, so a resend never
hides in the figures (a lost reply there fails the run after 30 s)."""


class SourceWalk:
    """The bench's cell without ROS: episodes of source boxes packed by the plans, containers opened.

    Boxes of episode ``e`` are ``generate("rand", boxes, default_rng([seed, e]))`` in ``source_layout``,
    unrotated; ``remaining`` are the ids still in the source.
    """

    def __init__(self, boxes: int, seed: int, clearance_m: float = 0.0):
        self.boxes, self.seed, self.episode, self.clearance_m = boxes, seed, -1, clearance_m
        self.new_episode()

    def new_episode(self) -> None:
        self.episode += 1
        self.units = generate("rand", self.boxes, np.random.default_rng([self.seed, self.episode]))
        corners = source_layout(self.units)
        self.sizes_m = self.units * METRES_PER_UNIT
        self.poses = np.tile(np.eye(4), (self.boxes, 1, 1))
        self.poses[:, :3, 3] = SOURCE_MIN_CORNER_M + (corners + self.units / 2) * METRES_PER_UNIT
        self.remaining = list(range(self.boxes))
        self.placements: list[tuple[int, int, tuple, tuple]] = []  # (container, state, corner, extent)
        self.open_container = 0

    def plan_problems(self, box_id: int, container: int, corner, extent) -> list[str]:
        """What is wrong with a plan putting ``box_id`` at ``corner`` (3,) with ``extent`` (3,) grid units."""
        corner, extent = np.asarray(corner), np.asarray(extent)
        if box_id not in self.remaining:
            return [f"box {box_id} is not in the source"]
        problems = []
        if not 0 <= container <= self.open_container:
            problems.append(f"container {container} is not open (open: {self.open_container})")
        if corner.min() < 0 or np.any(corner + extent > CONTAINER_SIZE):
            problems.append(f"slot {corner.tolist()} + {extent.tolist()} leaves the container")
        planned = sizes_in_units(self.sizes_m[box_id], METRES_PER_UNIT, self.clearance_m)[0]
        if sorted(extent.tolist()) != sorted(planned.tolist()):
            problems.append(f"extent {extent.tolist()} is no turn of box {box_id}'s {planned.tolist()} (its "
                            f"{self.units[box_id].tolist()} with {self.clearance_m} m clearance)")
        for other, _, other_corner, other_extent in self.placements:
            if other == container and np.all((corner < np.add(other_corner, other_extent))
                                             & (np.asarray(other_corner) < corner + extent)):
                problems.append(f"slot {corner.tolist()} + {extent.tolist()} overlaps {list(other_corner)}")
        return problems

    def pack(self, box_id: int, container: int, state: int, corner, extent) -> None:
        self.remaining.remove(box_id)
        self.placements.append((container, state, tuple(corner), tuple(extent)))
        if not self.remaining:
            self.new_episode()

    def full(self) -> None:
        """The open container takes no box: open the next one, or start over when it is empty already."""
        if any(c == self.open_container for c, *_ in self.placements):
            self.open_container += 1
        else:
            self.new_episode()


def run(args) -> dict:
    """Start the policy node, make the calls, return the figures."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from tapnet_interfaces.msg import CellState, PlacedBox, SourceScene
    from tapnet_interfaces.srv import GetNextPick
    from tapnet_perception.nodes.convert import LATCHED, detected_box, edges_to_msgs
    from tapnet_perception.oriented_precedence import extract_oriented_precedence
    from tapnet_perception.precedence import edges

    names = {getattr(GetNextPick.Response, n): n for n in
             ("OK", "NO_FEASIBLE_PLACEMENT", "STALE_SCENE", "INVALID_REQUEST", "POLICY_ERROR")}
    policy = subprocess.Popen(node_argv("tapnet_policy.nodes.policy_node", args.params,
                                        {"policy": args.policy, "target": args.target, "seed": args.seed,
                                         "source_kind": "rand"}), env=loopback.ros_env())
    rclpy.init()
    node = rclpy.create_node("pick_bench")
    executor = EventsExecutor() if args.client_executor == "events" else SingleThreadedExecutor()
    executor.add_node(node)
    wait = lambda future, seconds: executor.spin_until_future_complete(future, timeout_sec=seconds)  # noqa: E731
    scene_pub = node.create_publisher(SourceScene, "source_scene", LATCHED)
    cell_pub = node.create_publisher(CellState, "cell_state", LATCHED)
    client = node.create_client(GetNextPick, "get_next_pick")
    clearance_m = node_parameters(args.params, "policy").get("placement_clearance_m", 0.0)
    walk, sequence = SourceWalk(args.boxes, args.seed, clearance_m), 0

    def publish():
        nonlocal sequence
        sequence += 1
        cell = CellState(episode=walk.episode, revision=sequence, open_container=walk.open_container,
                         containers_opened=walk.open_container + 1, status="running")
        cell.placements = [PlacedBox(container_index=c, packing_state=s, corner=list(corner), extent=list(extent),
                                     pick_index=k) for k, (c, s, corner, extent) in enumerate(walk.placements)]
        scene = SourceScene(sequence=sequence)
        scene.header.frame_id = "world"
        ids = walk.remaining
        scene.boxes = [detected_box(i, walk.sizes_m[i], walk.poses[i]) for i in ids]
        prec = extract_oriented_precedence(walk.sizes_m[ids], walk.poses[ids], SOURCE_MIN_CORNER_M[2])
        scene.edges = edges_to_msgs(edges(prec, np.ones(prec.n, bool)), ids)
        cell_pub.publish(cell)  # before the scene: a request on the new scene must see the new placements
        scene_pub.publish(scene)

    def call(resend_s=None):
        """(reply, round trip ms) of one call on the latest scene, asking again while it is stale to the node,
        and with ``resend_s`` while no reply comes (the untimed warm-up calls, the first after discovery, whose
        replies can get lost: :mod:`.service_call`)."""
        while True:
            start = time.perf_counter()
            reply = service_call.answer(client, GetNextPick.Request(scene_sequence=sequence, only_box_id=-1), wait,
                                        30.0, resend_s, "get_next_pick")
            elapsed_ms = (time.perf_counter() - start) * 1e3
            if reply.status != GetNextPick.Response.STALE_SCENE:
                return reply, elapsed_ms
            stale[0] += 1
            time.sleep(STALE_WAIT_S)

    round_trip, decision, warmup, statuses, invalid, stale = [], [], [], {}, [], [0]
    try:
        if not client.wait_for_service(timeout_sec=120.0):
            raise TimeoutError("get_next_pick did not appear within 120 s")
        publish()
        time.sleep(args.scene_gap_ms / 1e3)
        for k in range(args.warmup + args.requests):
            reply, elapsed_ms = call(WARMUP_RESEND_S if k < args.warmup else None)
            status = names.get(reply.status, str(reply.status))
            if k < args.warmup:
                warmup.append(elapsed_ms)
            else:
                round_trip.append(elapsed_ms)
                decision.append(reply.decision_ms)
                statuses[status] = statuses.get(status, 0) + 1
            plan = reply.plan
            if status == "OK":
                problems = walk.plan_problems(plan.box_id, plan.container_index, plan.slot_corner, plan.slot_extent)
                if problems:
                    invalid.append({"request": k, "episode": walk.episode, "box": plan.box_id, "problems": problems})
                    walk.new_episode()
                else:
                    walk.pack(plan.box_id, plan.container_index, plan.packing_state, plan.slot_corner, plan.slot_extent)
            elif status == "NO_FEASIBLE_PLACEMENT":
                walk.full()
            else:
                raise RuntimeError(f"request {k}: {status}: {reply.message}")
            publish()
            time.sleep(args.scene_gap_ms / 1e3)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        policy.send_signal(signal.SIGINT)
        try:
            policy.wait(timeout=20)
        except subprocess.TimeoutExpired:  # a node that ignores SIGINT must not outlive the bench
            policy.kill()
            policy.wait()
    return {"policy": args.policy, "target": args.target, "boxes": args.boxes, "seed": args.seed,
            "client_executor": args.client_executor, "scene_gap_ms": args.scene_gap_ms,
            "requests": len(round_trip), "warmup_requests": args.warmup, "episodes_started": walk.episode + 1,
            "statuses": statuses, "stale_retries": stale[0], "invalid_plans": invalid,
            "round_trip_ms": stats_ms(round_trip), "decision_ms": stats_ms(decision),
            "transport_ms": stats_ms(np.subtract(round_trip, decision)),
            "warmup_round_trip_ms": warmup, "target_p95_ms": TARGET_P95_MS,
            "p95_met": bool(np.percentile(round_trip, 95) <= TARGET_P95_MS),
            "cpu_count": os.cpu_count(), "load_average": [round(v, 2) for v in os.getloadavg()]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="tapnet-pick-bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--requests", type=int, default=200, help="timed GetNextPick calls")
    parser.add_argument("--warmup", type=int, default=3,
                        help="untimed calls first (model load, kernel caches; a reply lost to discovery asked again)")
    parser.add_argument("--seed", type=int, default=0, help="seeds the boxes (episode e: seed, e) and the policy")
    parser.add_argument("--boxes", type=int, default=20, help="source boxes per episode")
    parser.add_argument("--policy", default="tapnet++", help="tapnet_policy.policies.make_policy spec")
    parser.add_argument("--target", choices=("single", "multi-all", "multi-last"), default="multi-last")
    parser.add_argument("--client-executor", choices=("events", "single"), default="events",
                        help="how the client waits for the answer: rclpy's EventsExecutor or SingleThreadedExecutor")
    parser.add_argument("--scene-gap-ms", type=float, default=20.0,
                        help="untimed pause between publishing a scene and asking on it")
    parser.add_argument("--params", nargs="+", default=[str(REPO_CONFIG)], metavar="FILE",
                        help="ROS parameter files of the policy node, a later file's values over an earlier one's")
    parser.add_argument("--out", required=True, help="JSON file written")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    if args.requests < 1:
        parser.error("--requests must be at least 1")
    loopback.enter()
    figures = run(args)
    write_json(args.out, figures)
    rt, dm = figures["round_trip_ms"], figures["decision_ms"]
    print(f"GetNextPick {args.policy} ({args.target}, {args.boxes} boxes), {figures['requests']} calls, "
          f"{args.client_executor} client: round trip "
          f"p50 {rt['p50']:.1f} / p95 {rt['p95']:.1f} / max {rt['max']:.1f} ms; decision p50 {dm['p50']:.1f} / "
          f"p95 {dm['p95']:.1f} ms; {len(figures['invalid_plans'])} invalid plans; load {figures['load_average']}; "
          f"wrote {args.out}")
    return 0 if not figures["invalid_plans"] else 1


if __name__ == "__main__":
    sys.exit(main())
