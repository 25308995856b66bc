"""`tapnet-cell`: the packing cell as one command, one process per node, in a loopback-only namespace.

    tapnet-cell --episodes K --seed S --out DIR [--boxes 20] [--target multi-last] [--policy SPEC]
                [--perception rgbd|truth] [--motion plan|teleport] [--soak N] [--fault F[,F...]]

Starts the sim, source and container perception, policy, motion executor, recorder and orchestrator nodes
(each ``python -m <module> --ros-args --params-file config/cell.yaml -p ...``), restarts a node that dies
(and gives up, stopping the cell, on one that crash-loops: ``RESTART_BURST`` exits within
``RESTART_WINDOW_S``), runs the episodes and writes under DIR: ``bag/`` (MCAP), ``episode_<k>.png``, ``logs/<node>.log`` and
``summary.json`` (C, N_t, delta_N_t per episode and their means, the policy's decision milliseconds, the modes
that ran, restarts, memory).
``--soak N`` runs N episodes and reports, for every node process (the orchestrator too), its resident memory
after the first and the last episode and the growth between them (MB and %, target <= 10 %), and the crashes
(restarts not caused by ``--fault``). Faults for the fault tests (:func:`parse_faults`): ``kill-policy@P``
SIGKILLs the policy node after P placements, ``drop-depth@N`` has the sim publish its N-th frame with the
source camera's depth all NaN.
"""
from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable

import yaml

from ..policies import CELL_POLICY, make_policy
from ..settings import Target
from . import loopback
from .episode import mean_of, stats_ms

REPO_CONFIG = loopback.REPO_CONFIG_DIR / "cell.yaml"
NODES = {
    "sim": "tapnet_sim.nodes.sim_node",
    "source_perception": "tapnet_perception.nodes.source_perception_node",
    "container_perception": "tapnet_perception.nodes.container_perception_node",
    "policy": "tapnet_policy.nodes.policy_node",
    "motion_executor": "tapnet_motion.nodes.executor_node",
    "recorder": "tapnet_policy.nodes.recorder_node",
}
"""Node processes beside the orchestrator, in start order (the recorder stops last)."""
ORCHESTRATOR = "tapnet_policy.nodes.orchestrator_node"
RESTART_BURST, RESTART_WINDOW_S = 5, 60.0
"""A node that exits this many times within this many seconds is failing at start (a bad parameter, a broken
install): restarting it again would only hide that, so the cell stops and says which node and why (its log's
last line). A node that dies now and then mid-run, as the fault test's policy does, is restarted."""
SOAK_MAX_GROWTH_PCT = 10.0
"""Issue 7: a soak run may grow no node's resident memory by more than this, first to last episode."""
TOPICS = ["cell_state|tapnet_interfaces/msg/CellState|latched", "source_scene|tapnet_interfaces/msg/SourceScene|latched",
          "container_state|tapnet_interfaces/msg/ContainerState|latched",
          "sim/ground_truth|tapnet_interfaces/msg/GroundTruth|latched",
          "measured_boxes|tapnet_interfaces/msg/MeasuredBoxes|latched",
          "source_scene/markers|visualization_msgs/msg/MarkerArray|latched",
          "container_state/markers|visualization_msgs/msg/MarkerArray|latched",
          "chosen_pick/markers|visualization_msgs/msg/MarkerArray|latched",
          "joint_states|sensor_msgs/msg/JointState|default",
          "/diagnostics|diagnostic_msgs/msg/DiagnosticArray|default"]
EVENT_TOPICS = ["chosen_pick/markers"]
"""Recorded topics whose every message counts: the orchestrator starts the first episode only once the
recorder is subscribed to them (``OrchestratorNode.wait_for_recorder``)."""


def node_parameters(params_files: list[str], node: str) -> dict:
    """The parameters ``params_files`` give node ``node``, a later file's value over an earlier one's, as
    ROS reads repeated ``--params-file`` (empty where they give none)."""
    merged = {}
    for path in params_files:
        with open(path, encoding="utf-8") as f:
            merged.update(((yaml.safe_load(f) or {}).get(node) or {}).get("ros__parameters") or {})
    return merged


def image_topics(params_files: list[str]) -> list[str]:
    """Recorder entries of the camera topics, at the QoS the sim publishes them with (its ``image_qos`` in
    ``params_files``, 'sensor' where unset as in the node). Taken best effort, reliable megabyte frames were
    mostly lost (a 5-box episode's bag kept 4 of 7 colour and 1 of 7 depth images)."""
    kind = "sensor" if node_parameters(params_files, "sim").get("image_qos", "sensor") == "sensor" else "reliable"
    return [f"{c}_camera/{k}|sensor_msgs/msg/{t}|{kind}" for c in ("source", "container")
            for k, t in (("color/image_raw", "Image"), ("depth/image_raw", "Image"), ("camera_info", "CameraInfo"))]


def node_argv(module: str, params_files: list[str], params: dict) -> list[str]:
    """Command line of node ``module`` reading ``params_files`` in order, with ``params`` overriding
    their values."""
    files = [arg for path in params_files for arg in ("--params-file", path)]
    overrides = [arg for key, value in params.items() for arg in ("-p", f"{key}:={value}")]
    return [sys.executable, "-m", module, "--ros-args", *files, *overrides]


FAULTS = ("kill-policy", "drop-depth")
"""What ``--fault`` can inject (``NAME@N``)."""


def parse_faults(spec: str) -> dict[str, list[int]]:
    """``--fault`` as ``{fault: [N, ...]}``: ``kill-policy@2,drop-depth@3`` -> ``{"kill-policy": [2],
    "drop-depth": [3]}``; ValueError naming an entry that is not ``NAME@N`` with a known name and N >= 1."""
    faults: dict[str, list[int]] = {name: [] for name in FAULTS}
    for entry in filter(None, spec.split(",")):
        name, _, count = entry.partition("@")
        if name not in FAULTS or not count.isdigit() or int(count) < 1:
            raise ValueError(f"--fault {entry!r}: expected NAME@N, N >= 1, NAME one of {', '.join(FAULTS)}")
        faults[name].append(int(count))
    return faults


def parse_args(argv) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="tapnet-cell", description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=1, help="episodes to run")
    parser.add_argument("--seed", type=int, default=0, help="seeds every episode's boxes (episode k: seed, k)")
    parser.add_argument("--out", required=True, help="output folder (bag, PNGs, summary.json, logs)")
    parser.add_argument("--boxes", type=int, default=20, help="source boxes per episode")
    parser.add_argument("--generator", default="rand", help="box generator: rand, fix, ppsg")
    parser.add_argument("--layout", choices=("stacked", "aligned"), default="stacked",
                        help="boxes dropped casually, or laid out axis-aligned")
    parser.add_argument("--target", choices=("single", "multi-all", "multi-last"), default="multi-last")
    parser.add_argument("--policy", default=CELL_POLICY, help="tapnet_policy.policies.make_policy spec")
    parser.add_argument("--perception", choices=("rgbd", "truth"), default="rgbd",
                        help="boxes from the source camera, or the simulator's ground truth")
    parser.add_argument("--motion", choices=("plan", "teleport"), default="plan",
                        help="planned arm motion, or the simulator moving the box")
    parser.add_argument("--soak", type=int, default=0, metavar="N", help="run N episodes and report memory growth")
    parser.add_argument("--fault", default="", help="faults to inject, comma-separated: kill-policy@P (SIGKILL "
                        "the policy node after P placements), drop-depth@N (the sim's N-th frame has no source depth)")
    parser.add_argument("--measure-held", action=argparse.BooleanOptionalAction, default=True,
                        help="re-measure a picked box with an uncertain extent before placing it")
    parser.add_argument("--measure-free", action=argparse.BooleanOptionalAction, default=True,
                        help="with --measure-held, also measure every free box with an uncertain extent before deciding")
    parser.add_argument("--bag-images", action=argparse.BooleanOptionalAction, default=True,
                        help="record the camera images in the bag")
    parser.add_argument("--params", nargs="+", default=[str(REPO_CONFIG)], metavar="FILE",
                        help="ROS parameter files of all nodes, a later file's values over an earlier one's "
                             "(e.g. config/cell.yaml config/far-wall-margin.yaml)")
    parser.add_argument("--timeout", type=float, default=1800.0, help="give up after this many seconds")
    return parser.parse_args(argv)


class Graph:
    """The node processes: start, supervise (restart what dies), stop; each one's log under DIR/logs."""

    def __init__(self, args, out: Path, depth_dropouts: list[int] = ()):
        """``depth_dropouts``: the sim's frames to publish without source depth (``--fault drop-depth@N``)."""
        self.args, self.out, self.depth_dropouts = args, out, list(depth_dropouts)
        (out / "logs").mkdir(parents=True, exist_ok=True)
        self.procs: dict[str, subprocess.Popen] = {}
        self.restarts = {name: 0 for name in NODES}
        self.exits: dict[str, list[float]] = {name: [] for name in NODES}
        self.stopping = False
        self.recorded = TOPICS + (image_topics(args.params) if args.bag_images else [])

    def argv(self, module: str, params: dict) -> list[str]:
        return node_argv(module, self.args.params, params)

    def node_params(self, name: str) -> dict:
        a = self.args
        return {"source_perception": {"mode": a.perception}, "motion_executor": {"mode": a.motion},
                **({"sim": {"depth_dropouts": self.depth_dropouts}} if self.depth_dropouts else {}),
                "policy": {"policy": a.policy, "seed": a.seed, "target": a.target, "source_kind": a.generator,
                           "marker_readers": 1,  # the recorder
                           **({"placement_clearance_m": 0.0} if a.motion == "teleport" else {})},
                "recorder": {"path": str(self.out / "bag"),
                             "topics": json.dumps(self.recorded)}}.get(name, {})

    def start(self, name: str) -> None:
        log = open(self.out / "logs" / f"{name}.log", "a")
        self.procs[name] = subprocess.Popen(self.argv(NODES[name], self.node_params(name)), stdout=log,
                                            stderr=subprocess.STDOUT, env=loopback.ros_env())

    def start_all(self) -> None:
        for name in NODES:
            self.start(name)

    def supervise(self, give_up: Callable[[str], None]) -> None:
        """Restart any node that crashes while the cell runs (or is killed by an injected fault); on a crash
        loop, or a node that shuts down cleanly, call ``give_up`` with the reason and restart nothing more."""
        while not self.stopping:
            for name, proc in list(self.procs.items()):
                if proc.poll() is not None and not self.stopping:
                    if proc.returncode == 0:  # shut down, not crashed: a Ctrl-C reaches every node of the group
                        give_up(f"node {name} shut down (exit 0: interrupted or told to stop)")
                        return
                    now = time.monotonic()
                    self.exits[name] = [t for t in self.exits[name] if now - t < RESTART_WINDOW_S] + [now]
                    if len(self.exits[name]) >= RESTART_BURST:
                        give_up(f"node {name} exited {RESTART_BURST} times within {RESTART_WINDOW_S:.0f} s "
                                f"(last exit code {proc.returncode}): {self.last_log_line(name)}")
                        return
                    self.restarts[name] += 1
                    print(f"tapnet-cell: {name} exited ({proc.returncode}); restarting", flush=True)
                    self.start(name)
            time.sleep(0.2)

    def last_log_line(self, name: str) -> str:
        """The last non-empty line of node ``name``'s log: for a crash, the exception."""
        lines = [l for l in (self.out / "logs" / f"{name}.log").read_text(errors="replace").splitlines() if l.strip()]
        return lines[-1].strip() if lines else "(empty log)"

    def memory_mb(self, others: dict[str, subprocess.Popen]) -> dict[str, float]:
        """Resident memory (MB) now of each node process and of ``others`` (name -> process)."""
        out = {}
        for name, proc in {**self.procs, **others}.items():
            try:
                status = Path(f"/proc/{proc.pid}/status").read_text()
                out[name] = int(next(l for l in status.splitlines() if l.startswith("VmRSS")).split()[1]) / 1024
            except (OSError, StopIteration):
                pass
        return out

    def stop(self) -> None:
        self.stopping = True
        order = [n for n in self.procs if n != "recorder"] + ["recorder"]
        for name in order:
            proc = self.procs[name]
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def run(args) -> int:
    out = Path(args.out)
    if (out / "bag").exists():  # the recorder never overwrites a bag; say so before starting anything
        print(f"tapnet-cell: error: {out / 'bag'} exists from an earlier run; move it away or choose "
              f"another --out", file=sys.stderr)
        return 2
    missing = [path for path in args.params if not Path(path).is_file()]
    if missing:  # every node would fail at start, and the recorder's topics need them
        print(f"tapnet-cell: error: --params {missing[0]}: no such file", file=sys.stderr)
        return 2
    try:
        faults = parse_faults(args.fault)
    except ValueError as error:
        print(f"tapnet-cell: error: {error}", file=sys.stderr)
        return 2
    try:  # a bad spec or model file would only make the policy node crash and be restarted forever
        make_policy(args.policy, args.seed, Target(args.target), args.generator)
    except ValueError as error:  # ModelFileError is one
        print(f"tapnet-cell: error: --policy {args.policy!r}: {error}", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    episodes = args.soak or args.episodes
    graph = Graph(args, out, faults["drop-depth"])
    graph.start_all()
    kill_at = faults["kill-policy"]
    orchestrator_params = {"episodes": episodes, "seed": args.seed, "box_count": args.boxes, "generator": args.generator,
                           "stacked": args.layout == "stacked", "target": args.target, "out_dir": str(out),
                           "measure_held": args.measure_held, "measure_free": args.measure_free,
                           "recorded_events": ",".join(EVENT_TOPICS)}
    start = time.monotonic()
    orchestrator = subprocess.Popen(graph.argv(ORCHESTRATOR, orchestrator_params), stdout=subprocess.PIPE,
                                    stderr=open(out / "logs" / "cell_orchestrator.log", "a"), text=True,
                                    env=loopback.ros_env())
    timer = threading.Timer(args.timeout, orchestrator.kill)
    timer.start()
    results, memory, error, placed, injected, interrupted = [], [], None, 0, 0, False
    decisions: list[list[float]] = [[]]  # the policy's decision_ms of each placement, one list an episode
    crash_loop = []

    def give_up(reason: str) -> None:
        crash_loop.append(reason)
        print(f"tapnet-cell: error: {reason}; stopping the cell", file=sys.stderr, flush=True)
        orchestrator.send_signal(signal.SIGINT)
        threading.Timer(15.0, orchestrator.kill).start()  # in case it hangs on the dead node

    threading.Thread(target=graph.supervise, args=(give_up,), daemon=True).start()
    try:
        for line in orchestrator.stdout:
            if not line.startswith("CELL_EVENT "):
                continue
            event = json.loads(line[len("CELL_EVENT "):])
            if event["event"] == "placed":
                placed += 1
                decisions[-1].append(event["decision_ms"])
                if placed in kill_at:
                    print(f"tapnet-cell: fault injection: SIGKILL policy after {placed} placements", flush=True)
                    graph.procs["policy"].kill()
                    injected += 1
            elif event["event"] == "episode_done":
                results.append({**event, "decision_ms": stats_ms(decisions[-1])})
                decisions.append([])
                memory.append(graph.memory_mb({"cell_orchestrator": orchestrator}))
                print(f"episode {event['episode']}: C = {event['C']:.3f}  N_t = {event['N_t']}  delta_N_t = "
                      f"{event['delta_N_t']}  packed {event['packed']}/{event['total']}  ({event['status']}, "
                      f"{event['wall_s']} s)", flush=True)
            elif event["event"] == "error":
                error = event["message"]
    except KeyboardInterrupt:
        # Stop everything and still write what the finished episodes measured (the timer thread would
        # otherwise keep this process alive, and the nodes running, until the timeout).
        interrupted, error = True, "interrupted (SIGINT)"
        print("tapnet-cell: interrupted; stopping the graph", file=sys.stderr, flush=True)
        orchestrator.send_signal(signal.SIGINT)
    try:
        code = orchestrator.wait(timeout=15 if interrupted else None)
    except subprocess.TimeoutExpired:
        orchestrator.kill()
        code = orchestrator.wait()
    timer.cancel()
    graph.stop()
    error = crash_loop[0] if crash_loop and not interrupted else error
    summary = {"episodes": results, "C_mean": mean_of(results, "C"), "N_t_mean": mean_of(results, "N_t"),
               "delta_N_t_mean": mean_of(results, "delta_N_t"),
               "decision_ms": stats_ms([ms for episode in decisions for ms in episode]),
               "modes": {"perception": args.perception, "motion": args.motion, "policy": args.policy,
                         "measure_held": args.measure_held, "measure_free": args.measure_free,
                         "target": args.target, "generator": args.generator, "layout": args.layout, "boxes": args.boxes},
               "seed": args.seed, "restarts": graph.restarts,
               "crashes": {n: r - (injected if n == "policy" else 0) for n, r in graph.restarts.items()},
               "wall_s": round(time.monotonic() - start, 1),
               "bag": str(out / "bag"), "error": error, "orchestrator_exit": code}
    if memory:
        first, last = memory[0], memory[-1]
        growth_pct = {n: round(100 * (last.get(n, 0) - v) / v, 1) for n, v in first.items()}
        summary["memory_mb"] = {"first_episode": first, "last_episode": last,
                                "growth": {n: round(last.get(n, 0) - v, 1) for n, v in first.items()},
                                "growth_pct": growth_pct, "max_growth_pct": max(growth_pct.values()),
                                "target_growth_pct": SOAK_MAX_GROWTH_PCT,
                                "per_episode": {n: [round(m.get(n, 0), 1) for m in memory] for n in first}}
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(f"C mean {summary['C_mean']}, N_t mean {summary['N_t_mean']}, delta_N_t mean {summary['delta_N_t_mean']} "
          f"over {len(results)} episodes ({args.perception} perception, {args.motion} motion); wrote {out}/summary.json")
    if args.soak and memory:
        growth = summary["memory_mb"]
        print(f"memory growth first -> last episode, MB: {json.dumps(growth['growth'])}; %: "
              f"{json.dumps(growth['growth_pct'])} (max {growth['max_growth_pct']} %, target <= "
              f"{SOAK_MAX_GROWTH_PCT} %); crashes: {json.dumps(summary['crashes'])}")
    if interrupted:
        return 130
    return 0 if code == 0 and len(results) == episodes else 1


def stoppable_by_sigint() -> None:
    """Take SIGINT as KeyboardInterrupt even where it was ignored: a shell without job control starts
    background commands with SIGINT ignored, and Python then leaves it so, but Ctrl-C (or `kill -INT`)
    must still stop the cell and write its summary."""
    signal.signal(signal.SIGINT, signal.default_int_handler)


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    stoppable_by_sigint()
    loopback.enter()
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
