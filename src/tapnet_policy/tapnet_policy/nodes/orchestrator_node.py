"""Cell orchestrator node: runs the episodes. Resets the scene, waits for the perceived scene, asks
``get_next_pick``, sends the plan to ``execute_pick_place``, records the placement in the latched
``cell_state``, re-perceives (``sim/capture``), opens a new container (``sim/swap_container``) when the policy
finds no feasible placement in a multi setting, and stops when the source is empty or nothing more fits.

A failed plan or execution is reported and the policy is asked for another box (``exclude_box_ids``); a
policy that is down or restarting is waited for. Each finished episode prints one ``CELL_EVENT {json}`` line
and writes ``<out_dir>/episode_<k>.png``.
"""
from __future__ import annotations

import json
import os
import threading
import time

import numpy as np
import rclpy
from rclpy.action import ActionClient
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from tapnet_interfaces.action import ExecutePickPlace
from tapnet_interfaces.msg import CellState, GroundTruth, PlacedBox, SourceScene
from tapnet_interfaces.srv import Capture, GetNextPick, ResetScene, SwapContainer
from tapnet_perception.nodes.convert import LATCHED, box_arrays, stamp_ns

from ..settings import Target
from . import episode
from ..decision import sizes_in_units

Response = GetNextPick.Response
EVENT = "CELL_EVENT "
"""Prefix of the machine-readable lines the launcher reads from this node's stdout."""
NOTHING_MOVED = ("plan:", "teleport:")
"""Failure messages after which the source is as it was: ask again on the same scene."""


def emit(kind: str, **fields) -> None:
    print(EVENT + json.dumps({"event": kind, **fields}), flush=True)


class OrchestratorNode(Node):

    def __init__(self):
        super().__init__("cell_orchestrator")
        param = lambda name, default: self.declare_parameter(name, default).value  # noqa: E731
        self.episodes, self.seed = param("episodes", 1), param("seed", 0)
        self.box_count, self.generator, self.stacked = param("box_count", 20), param("generator", "rand"), param("stacked", True)
        self.target = Target(param("target", "multi-last"))
        self.out_dir = param("out_dir", "")
        self.container_size = tuple(param("container_size_units", [100, 100, 100]))
        self.metres_per_unit = param("metres_per_unit", 0.004)
        self.timeout_s = param("timeout_s", 60.0)
        self.max_scene_retries = param("max_scene_retries", 2)
        self.scene: SourceScene | None = None
        self.truth: GroundTruth | None = None
        self.create_subscription(SourceScene, "source_scene", self.on_scene, LATCHED)
        self.create_subscription(GroundTruth, "sim/ground_truth", self.on_truth, LATCHED)
        self.cell_pub = self.create_publisher(CellState, "cell_state", LATCHED)
        self.policy = self.create_client(GetNextPick, "get_next_pick")
        self.reset = self.create_client(ResetScene, "sim/reset_scene")
        self.capture = self.create_client(Capture, "sim/capture")
        self.swap = self.create_client(SwapContainer, "sim/swap_container")
        self.executor_client = ActionClient(self, ExecutePickPlace, "execute_pick_place")
        self.revision = 0

    def on_scene(self, msg):
        self.scene = msg

    def on_truth(self, msg):
        self.truth = msg

    # ---- plumbing --------------------------------------------------------------------------------------
    def call(self, client, request, what: str):
        """Call a service from the main thread, waiting for it to exist; TimeoutError after ``timeout_s``."""
        deadline = time.monotonic() + self.timeout_s
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{what} is not available")
            time.sleep(0.05)
        return self.wait(client.call_async(request), what, deadline)

    def wait(self, future, what: str, deadline: float | None = None):
        deadline = deadline or time.monotonic() + self.timeout_s
        while not future.done():
            if time.monotonic() > deadline:
                raise TimeoutError(f"no answer from {what}")
            time.sleep(0.005)
        return future.result()

    def wait_latest(self, attribute: str, stamp) -> object:
        """The latest message of ``attribute`` stamped at or after ``stamp``; recaptures once on a timeout."""
        for _ in range(3):
            deadline = time.monotonic() + self.timeout_s / 3
            while time.monotonic() < deadline:
                msg = getattr(self, attribute)
                if msg is not None and stamp_ns(msg.header.stamp) >= stamp_ns(stamp):
                    return msg
                time.sleep(0.01)
            self.get_logger().warn(f"no {attribute} after the capture: capturing again")
            stamp = self.call(self.capture, Capture.Request(), "sim/capture").stamp
        raise TimeoutError(f"no {attribute} arrived after three captures")

    def publish_cell(self, state: CellState) -> None:
        self.revision += 1
        state.revision = self.revision
        state.header.stamp = self.get_clock().now().to_msg()
        self.cell_pub.publish(state)

    def ask(self, sequence: int, excluded: set[int]):
        """GetNextPick, waiting out a policy that is down or restarting (POLICY_ERROR, no service)."""
        request = GetNextPick.Request(scene_sequence=sequence, only_box_id=-1, exclude_box_ids=sorted(excluded))
        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                reply = self.call(self.policy, request, "get_next_pick")
            except TimeoutError:
                reply = None
            if reply is not None and reply.status not in (Response.POLICY_ERROR, Response.STALE_SCENE):
                return reply
            if time.monotonic() > deadline:
                return reply
            time.sleep(0.2)

    def execute(self, plan):
        handle = self.wait(self.executor_client.send_goal_async(ExecutePickPlace.Goal(plan=plan)), "goal reply")
        if not handle.accepted:
            return False, "executor refused the goal"
        outcome = self.wait(handle.get_result_async(), "execute_pick_place", time.monotonic() + 10 * self.timeout_s)
        return outcome.result.success, outcome.result.message

    # ---- episodes --------------------------------------------------------------------------------------
    def run(self) -> list[dict]:
        while not (self.executor_client.wait_for_server(timeout_sec=1.0) and self.policy.wait_for_service(timeout_sec=1.0)):
            self.get_logger().info("waiting for execute_pick_place and get_next_pick")
        return [self.run_episode(k) for k in range(self.episodes)]

    def run_episode(self, k: int) -> dict:
        start = time.monotonic()
        cell = CellState(episode=k, open_container=0, containers_opened=1, status="running")
        self.publish_cell(cell)
        reset = self.call(self.reset, ResetScene.Request(episode=k, seed=self.seed * 100_003 + k, box_count=self.box_count,
                                                         generator=self.generator, stacked=self.stacked), "sim/reset_scene")
        if not reset.success:
            raise RuntimeError(f"scene reset failed: {reset.message}")
        truth = self.wait_latest("truth", reset.stamp)
        _, true_sizes_m, _ = box_arrays(truth.boxes)
        stamp, excluded, failures, records, retries = reset.stamp, set(), [], [], 0
        max_attempts = 3 * len(truth.boxes)
        attempts, status = 0, "done"
        while True:
            scene = self.wait_latest("scene", stamp)
            if not scene.boxes:
                break
            if attempts >= max_attempts:
                status = f"stuck: {attempts} pick attempts"
                break
            reply = self.ask(scene.sequence, excluded)
            if reply is None or reply.status in (Response.POLICY_ERROR, Response.STALE_SCENE, Response.INVALID_REQUEST):
                failures.append(f"policy: {reply.message if reply else 'no answer'}")
                retries += 1
                if retries > self.max_scene_retries:
                    status = f"stuck: {failures[-1]}"
                    break
                stamp = self.call(self.capture, Capture.Request(), "sim/capture").stamp
                continue
            if reply.status == Response.NO_FEASIBLE_PLACEMENT:
                if excluded and retries < self.max_scene_retries:
                    retries, excluded = retries + 1, set()
                    stamp = self.call(self.capture, Capture.Request(), "sim/capture").stamp
                    continue
                opened = any(r[0] == cell.open_container for r in records)
                if self.target.multi and opened:
                    cell.open_container += 1
                    cell.containers_opened = cell.open_container + 1
                    self.call(self.swap, SwapContainer.Request(container_index=cell.open_container), "sim/swap_container")
                    self.publish_cell(cell)
                    emit("container_opened", episode=k, container=cell.open_container)
                    excluded, stamp = set(), self.call(self.capture, Capture.Request(), "sim/capture").stamp
                    continue
                status = "done" if not self.target.multi else f"stuck: {reply.message}"
                break
            attempts += 1
            plan = reply.plan
            success, message = self.execute(plan)
            if success:
                records.append((plan.container_index, len(records), plan.packing_state, tuple(plan.slot_corner),
                                tuple(plan.slot_extent)))
                cell.placements.append(PlacedBox(container_index=plan.container_index, packing_state=plan.packing_state,
                                                 corner=list(plan.slot_corner), extent=list(plan.slot_extent),
                                                 size=plan.box_size, pick_index=len(records) - 1))
                self.publish_cell(cell)
                emit("placed", episode=k, pick=len(records), box=plan.box_id, container=plan.container_index,
                     decision_ms=round(reply.decision_ms, 2))
                excluded, retries = set(), 0
            else:
                failures.append(message)
                emit("pick_failed", episode=k, box=plan.box_id, reason=message)
                if message.startswith(NOTHING_MOVED):
                    excluded.add(plan.box_id)
                    continue
                excluded = set()
            stamp = self.call(self.capture, Capture.Request(), "sim/capture").stamp
        cell.done, cell.status = True, status
        self.publish_cell(cell)
        final_truth = self.wait_latest("truth", self.call(self.capture, Capture.Request(), "sim/capture").stamp)
        true_units = sizes_in_units(true_sizes_m, self.metres_per_unit)
        result = episode.episode_result(records, cell.containers_opened, self.container_size, true_units, self.target.multi)
        locations = np.asarray(final_truth.location)
        result.update(episode=k, status=status, attempts=attempts, failures=failures,
                      packed_in_truth=int((locations >= 0).sum()), left_in_source=int((locations == -1).sum()),
                      dropped=int((locations == -2).sum()), wall_s=round(time.monotonic() - start, 2))
        if self.out_dir:
            png = os.path.join(self.out_dir, f"episode_{k:03d}.png")
            episode.render_episode(records, cell.containers_opened, self.container_size, png,
                                   f"episode {k}: C = {result['C']:.3f}, N_t = {result['N_t']}")
            result["png"] = png
        emit("episode_done", **result)
        return result


def main(args=None):
    rclpy.init(args=args)
    node = OrchestratorNode()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    code = 0
    try:
        node.run()
        emit("all_done")
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 130
    except Exception as error:
        node.get_logger().error(f"cell stopped: {type(error).__name__}: {error}")
        emit("error", message=f"{type(error).__name__}: {error}")
        code = 1
    finally:
        rclpy.try_shutdown()
        spinner.join(timeout=5)
        node.destroy_node()
    raise SystemExit(code)


if __name__ == "__main__":
    main()
