"""Cell orchestrator node: runs the episodes. Resets the scene, waits for the perceived scene, asks
``get_next_pick``, sends the plan to ``execute_pick_place``, records the placement in the latched
``cell_state``, re-perceives (``sim/capture``), opens a new container (``sim/swap_container``) when the policy
finds no feasible placement in a multi setting, and stops when the source is empty, nothing more fits, or
the arm can pick none of the boxes left (another container would not help them).

Before the policy is asked about a scene, the motion executor says which faces of its boxes the arm cannot
take where they lie (``check_grasps``: out of reach, the tool or arm in a wall or a neighbour), and the
policy is asked for none of those faces (``exclude_grasp_box_ids``/``_axes``/``_sides``). A failed
execution is reported and the policy is asked for another box (``exclude_box_ids``), a failed motion plan
for another grasp (that box by another face, or another box); a policy that is down or restarting is
waited for. With ``measure_held``, a chosen box
with an uncertain extent is first shown held to the sim's measuring camera (``sim/present_held_box``, a
shortcut for the executor lifting it there between pick and place), measured
(``tapnet_perception.held_box``) and planned again with its measured size (``only_box_id``: as held, else
put back and grasped by any free face, ``any_grasp``); when the
policy packs nothing, a box that its uncertain extent may have kept out is picked and measured
(``tapnet_policy.held_measure``). Every measurement is remembered with the box's pose and published
(latched ``measured_boxes``), so that the boxes measured and left where they lie are perceived as measured
from then on (``tapnet_perception.measured_boxes``); the orchestrator takes only scenes that include its
latest measurements. A frame the perception nodes refuse (``/diagnostics``,
``tapnet_perception.nodes.frame_status``) is captured again at once, as one that never arrives is after a
third of ``timeout_s``; three captures without a result give up. Each finished episode prints one
``CELL_EVENT {json}`` line and writes ``<out_dir>/episode_<k>.png``; its ``phase_s`` says where the episode's wall time went (reset,
perceive, check, ask, measure, execute, capture, render; seconds).
"""
from __future__ import annotations

import itertools
import json
import os
import threading
import time
from collections import defaultdict
from contextlib import contextmanager

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.action import ActionClient
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from tapnet_interfaces.action import ExecutePickPlace
from tapnet_interfaces.msg import CellState, ContainerState, GroundTruth, MeasuredBoxes, PlacedBox, SourceScene
from tapnet_interfaces.srv import Capture, CheckGrasps, GetNextPick, PresentHeldBox, ResetScene, SwapContainer
from tapnet_perception.held_box import measure_held_box
from tapnet_perception.measured_boxes import up_face
from tapnet_perception.nodes.convert import LATCHED, box_arrays, detected_box, image_to_array, matrix_to_pose, \
    pose_to_matrix, set_vector, stamp_ns
from tapnet_perception.nodes import frame_status
from tapnet_perception.rgbd import RgbdFrame

from ..container_check import unseen_placements
from ..settings import Target
from . import episode, service_call
from ..decision import matching_axes, sizes_in_units
from .. import held_measure

Response = GetNextPick.Response
EVENT = "CELL_EVENT "
"""Prefix of the machine-readable lines the launcher reads from this node's stdout."""
MAX_PLAN_FAILURES_PER_BOX = 10
"""An episode gives up after this many grasps per source box without a motion plan (nothing moved by them,
so they are not pick attempts): beyond it the exclusions only cycle."""
PERCEIVED_FROM = {"scene": frame_status.CAMERAS["source"], "container": frame_status.CAMERAS["container"]}
"""The camera whose frames each perceived message ``wait_latest`` waits for comes from."""
Outcome = ExecutePickPlace.Result
GRASP_FAILED = (Outcome.NO_MOTION, Outcome.FACE_BLOCKED)
"""Execution outcomes after which the source is as it was and only that grasp fails: the motion planner found
no motion for it (out of reach, the arm blocked at the pick, ...), or another box stands where the gripper
needs room at the face it takes. The policy is asked again on the same scene for another grasp (the box by
another face, or another box)."""
BOX_REFUSED = (Outcome.NO_BOX, Outcome.COVERED)
"""Outcomes after which the source is as it was and the box cannot be taken by any face: no box where the
plan's cup would meet one, or another box lying on it. That box is left out."""


QUERY_ANSWER_S = 10.0
"""How long a ``get_next_pick`` or ``check_grasps`` request waits for its reply before it is asked again
(within ``timeout_s``; :mod:`.service_call` says why replies get lost). These two services only answer
questions, so asking again is safe, and a lost reply costs this, not ``timeout_s``.
A decision takes far less (a GetNextPick round trip of p95 at most 0.11 s with 20 boxes in
``tapnet-pick-bench``, the slowest search included), so a reply still being worked out is not abandoned."""


SAME_BOX_M = 0.002
"""A placed box's pose at the pick within this of a measured box's pose is that box (m): both are the one
measured pose, passed along, so any tolerance would do; another box is centimetres away."""


def grasp_exclusions(faces: set[tuple[int, int, int]]) -> dict:
    """GetNextPick request fields excluding ``faces``, (box id, perceived local axis, side +-1) triples."""
    ordered = sorted(faces)
    return {"exclude_grasp_box_ids": [box for box, _, _ in ordered],
            "exclude_grasp_axes": [axis for _, axis, _ in ordered],
            "exclude_grasp_sides": [side for _, _, side in ordered]}


def both_faces(grasps: set[tuple[int, int]]) -> set[tuple[int, int, int]]:
    """The faces of (box id, local axis) grasps, both sides: a grasp whose plan failed is left out by its
    axis, as before faces were left out one by one (its failure may lie at the slot, which the other face of
    the axis reaches in the same orientation)."""
    return {(box, axis, side) for box, axis in grasps for side in (1, -1)}


def untakeable_faces(box_ids, axes, sides) -> set[tuple[int, int, int]]:
    """(box id, local axis, side) faces of a CheckGrasps answer (pairwise ``box_ids``, ``axes``, ``sides``).
    Left out face by face: a box's side faces along one axis can look away from the arm (out of reach) and
    at it. Left out by their axis only when neither could be taken, as before the sixteenth session, 15 of
    the 40 grasps without a motion in an arm benchmark had no IK at the pick; the two looked into were the
    far face of an axis whose near face the arm could take."""
    return {(int(box), int(axis), int(side)) for box, axis, side in zip(box_ids, axes, sides)}


def can_pick_any(scene: SourceScene, blocked: set[tuple[int, int, int]]) -> bool:
    """Whether some box of ``scene`` has a face not ``blocked`` ((box id, local axis, side) faces the arm
    cannot take or failed to pick by): only such a box can gain from another container."""
    return any((box.id, axis, side) not in blocked for box in scene.boxes for axis in range(3) for side in (1, -1))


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
        self.measure_held = param("measure_held", False)
        self.measure_free_boxes = param("measure_free", True)
        self.measured_tips: set[tuple[float, ...]] = set()
        """Tip positions (to the cm) that ``measure_free`` measured from this episode."""
        self.recorded_events = [t for t in param("recorded_events", "").split(",") if t]
        self.scene: SourceScene | None = None
        self.truth: GroundTruth | None = None
        self.container: ContainerState | None = None
        self.create_subscription(SourceScene, "source_scene", self.on_scene, LATCHED)
        self.create_subscription(GroundTruth, "sim/ground_truth", self.on_truth, LATCHED)
        self.create_subscription(ContainerState, "container_state", self.on_container, LATCHED)
        self.refused: dict[str, tuple[int, str]] = {}
        """Camera to (stamp ns, message) of its latest frame perception refused."""
        self.create_subscription(DiagnosticArray, frame_status.TOPIC, self.on_diagnostics, 10)
        self.cell_pub = self.create_publisher(CellState, "cell_state", LATCHED)
        self.measured_pub = self.create_publisher(MeasuredBoxes, "measured_boxes", LATCHED)
        self.measured = MeasuredBoxes()
        """The boxes measured held this episode, where they lie; published before the next scene is taken."""
        self.measured_keys = itertools.count()
        self.published_measured: tuple[int, ...] | None = None
        """Ids of the measured boxes last published: a box measured and placed in one step changes nothing."""
        self.policy = self.create_client(GetNextPick, "get_next_pick")
        self.reset = self.create_client(ResetScene, "sim/reset_scene")
        self.capture = self.create_client(Capture, "sim/capture")
        self.swap = self.create_client(SwapContainer, "sim/swap_container")
        self.present = self.create_client(PresentHeldBox, "sim/present_held_box")
        self.check_grasps = self.create_client(CheckGrasps, "check_grasps")
        self.executor_client = ActionClient(self, ExecutePickPlace, "execute_pick_place")
        self.revision = 0
        self.phase_s: dict[str, float] = defaultdict(float)

    def on_scene(self, msg):
        self.scene = msg

    def on_truth(self, msg):
        self.truth = msg

    def on_container(self, msg):
        self.container = msg

    def on_diagnostics(self, msg: DiagnosticArray):
        for camera in PERCEIVED_FROM.values():
            for refusal in frame_status.refused_frames(msg, camera):
                if refusal[0] > self.refused.get(camera, (-1, ""))[0]:
                    self.refused[camera] = refusal

    # ---- plumbing --------------------------------------------------------------------------------------
    @contextmanager
    def phase(self, name: str):
        """Add the wall time of the block to this episode's ``phase_s[name]``."""
        start = time.monotonic()
        try:
            yield
        finally:
            self.phase_s[name] += time.monotonic() - start

    def capture_stamp(self):
        """Render and publish both cameras now; the stamp of the frames."""
        with self.phase("capture"):
            return self.call(self.capture, Capture.Request(), "sim/capture").stamp

    def call(self, client, request, what: str, resend_s: float | None = None):
        """Call a service from the main thread, waiting for it to exist; TimeoutError after ``timeout_s``.
        With ``resend_s`` (pure queries only) the request is asked again whenever no reply came within that
        (:mod:`.service_call`)."""
        deadline = time.monotonic() + self.timeout_s
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{what} is not available")
            time.sleep(0.05)
        return service_call.answer(client, request, service_call.sleeping, deadline - time.monotonic(), resend_s,
                                   what, self.get_logger().warn)

    def wait(self, future, what: str, deadline: float | None = None):
        service_call.sleeping(future, (deadline or time.monotonic() + self.timeout_s) - time.monotonic())
        if not future.done():
            raise TimeoutError(f"no answer from {what}")
        return future.result()

    def wait_latest(self, attribute: str, stamp, measurements_revision: int = 0) -> object:
        """The latest message of ``attribute`` stamped at or after ``stamp`` (and, for a scene, with
        ``measurements_revision`` or a later one applied); captures again when none comes within a third of
        ``timeout_s`` or perception refuses the frame, TimeoutError after three captures."""
        camera = PERCEIVED_FROM.get(attribute)
        for _ in range(3):
            deadline, why = time.monotonic() + self.timeout_s / 3, f"no {attribute} after the capture"
            while time.monotonic() < deadline:
                msg = getattr(self, attribute)
                if msg is not None and stamp_ns(msg.header.stamp) >= stamp_ns(stamp) and \
                        getattr(msg, "measurements_revision", 0) >= measurements_revision:
                    return msg
                refused_ns, message = self.refused.get(camera, (-1, ""))
                if refused_ns >= stamp_ns(stamp):
                    why = f"{camera} {message}"
                    break
                time.sleep(0.01)
            self.get_logger().warn(f"{why}: capturing again")
            stamp = self.capture_stamp()
        raise TimeoutError(f"no {attribute} after three captures ({why})")

    def latest_scene(self, stamp) -> SourceScene:
        """The scene captured at or after ``stamp`` with every measurement made so far applied (publishing
        the ones not yet published)."""
        keys = tuple(b.id for b in self.measured.boxes)
        if keys != self.published_measured:
            self.measured.revision += 1
            self.measured.header.stamp = self.get_clock().now().to_msg()
            self.measured_pub.publish(self.measured)
            self.published_measured = keys
        with self.phase("perceive"):
            return self.wait_latest("scene", stamp, self.measured.revision)

    def remember(self, size_m, pose) -> None:
        """Remember a box measured held: ``size_m`` and its world ``pose`` where it lies."""
        self.measured.boxes.append(detected_box(next(self.measured_keys), size_m, pose_to_matrix(pose)))

    def forget(self, plan) -> None:
        """Forget the measurement of the box ``plan`` took (its box pose at the pick is the measured one: the
        plan was made from the measurement, or from a scene that applied it). Placed, the box left the
        source; its execution failed, the box may not lie where it was measured, and perceived afresh it is
        not sent for again to a pose that is no longer true."""
        picked = pose_to_matrix(plan.box_pose)[:3, 3]
        self.measured.boxes = [b for b in self.measured.boxes
                               if np.linalg.norm(pose_to_matrix(b.pose)[:3, 3] - picked) > SAME_BOX_M]

    def publish_cell(self, state: CellState) -> None:
        self.revision += 1
        state.revision = self.revision
        state.header.stamp = self.get_clock().now().to_msg()
        self.cell_pub.publish(state)

    def ask(self, sequence: int, excluded: set[int], request: GetNextPick.Request | None = None,
            grasps: set[tuple[int, int, int]] = frozenset()):
        """GetNextPick (``request``, or any box but ``excluded`` by any face but ``grasps``, (box id, local
        axis, side) faces), waiting out a policy that is down or restarting (POLICY_ERROR, no service)."""
        request = request or GetNextPick.Request(scene_sequence=sequence, only_box_id=-1,
                                                 exclude_box_ids=sorted(excluded), **grasp_exclusions(grasps))
        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                reply = self.call(self.policy, request, "get_next_pick", QUERY_ANSWER_S)
            except TimeoutError:
                reply = None
            if reply is not None and reply.status not in (Response.POLICY_ERROR, Response.STALE_SCENE):
                return reply
            if time.monotonic() > deadline:
                return reply
            time.sleep(0.2)

    def untakeable(self, scene: SourceScene) -> set[tuple[int, int, int]]:
        """(box id, local axis, side) faces of ``scene`` the arm cannot take (``check_grasps``), waiting until
        the executor holds the scene; none (and a warning) if it does not answer within ``timeout_s``."""
        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                reply = self.call(self.check_grasps, CheckGrasps.Request(scene_sequence=scene.sequence), "check_grasps",
                                  QUERY_ANSWER_S)
            except TimeoutError:
                reply = None
            if reply is not None and reply.success:
                return untakeable_faces(reply.box_ids, reply.axes, reply.sides)
            if time.monotonic() > deadline:
                self.get_logger().warn(f"check_grasps on scene {scene.sequence}: "
                                       f"{reply.message if reply else 'no answer'}; asking for any grasp")
                return set()
            time.sleep(0.05)

    def measured_plan(self, sequence: int, box, world_T_tip_pick: np.ndarray, grasps: set[tuple[int, int, int]]):
        """(plan, "", False) for perceived ``box`` (a DetectedBox) measured as held by a tip at
        ``world_T_tip_pick``, by none of ``grasps`` (``ask``'s), or (None, why, box_refused): ``box_refused``
        when the measured box fits nowhere, else the tip's grasp failed (it could not be shown or measured).

        A plan that places the box as held keeps the tip where the cup took it: the measured box's face
        centre, where the policy puts the tip, lies under a neighbour when perception saw only the part of
        the top beside that neighbour, and a cup sent there takes the neighbour (the teleport put such
        neighbours, of another size, into slots planned for the measured box)."""
        box_id = box.id
        measured_size, measured_pose, why = self.measure(box_id, world_T_tip_pick)
        if measured_size is None:
            return None, why, False
        request = GetNextPick.Request(scene_sequence=sequence, only_box_id=box_id, **grasp_exclusions(grasps))
        set_vector(request.measured_size, measured_size)
        request.measured_pose = matrix_to_pose(measured_pose)
        # Placed as held first; else put back and picked again by another free face (most boxes that fit a
        # part-filled container only fit it on their side).
        for request.any_grasp in (False, True):
            with self.phase("ask"):
                reply = self.ask(sequence, set(), request)
            if reply is not None and reply.status == Response.OK:
                if not request.any_grasp:
                    reply.plan.pick_pose = matrix_to_pose(world_T_tip_pick)
                return reply.plan, "", False
        why = f"measure: box {box_id} measured {np.round(measured_size, 3).tolist()} m: " \
              f"{reply.message if reply else 'no answer'}"
        return None, why, True

    def measure(self, box_id: int, world_T_tip_pick: np.ndarray):
        """(size (3,) m, world_T_box where it lies, "") of perceived box ``box_id`` picked by a tip at
        ``world_T_tip_pick`` and measured held, remembered (``measured_boxes``); (None, None, why) when it
        could not be shown or measured."""
        with self.phase("measure"):
            shown = self.call(self.present, PresentHeldBox.Request(tip_pose=matrix_to_pose(world_T_tip_pick)),
                              "sim/present_held_box")
            if not shown.success:
                return None, None, f"measure: {shown.message}"
            camera_T = pose_to_matrix(shown.camera_pose)
            frame = RgbdFrame(color=image_to_array(shown.color), depth=image_to_array(shown.depth),
                              K=np.asarray(shown.camera_info.k, float).reshape(3, 3), world_T_camera=camera_T,
                              support_z=float(camera_T[2, 3]) - 1.0)  # held boxes rest on nothing
            world_T_tip_held = pose_to_matrix(shown.held_tip_pose)
            measured = measure_held_box(frame, world_T_tip_held)
        if measured.status != "ok":
            return None, None, f"measure: box {box_id} held: {measured.status}"
        world_T_box = held_measure.picked_pose(world_T_tip_pick, world_T_tip_held, measured.world_T_box)
        self.remember(measured.size, matrix_to_pose(world_T_box))
        return measured.size, world_T_box, ""

    def measure_free(self, scene: SourceScene, avoided: set[tuple[int, int, int]]) -> list[str]:
        """Measure held every box of ``scene`` that nothing lies on and whose extent is uncertain (and could
        fit), by its top, unless that grasp is ``avoided`` or was measured from before this episode (a
        measurement that perception could not match to the box's detection is not repeated); the failures.

        Then the policy ranks, and a search's rollouts pack, every box it may choose by its measured size;
        with the chosen box alone measured, the others' guessed extents steer the choice."""
        failures = []
        for box_id, up_axis, up_side, tip in self.worth_measuring(scene, set()):
            where = tuple(np.round(tip[:3, 3], 2))
            if (box_id, up_axis, up_side) in avoided or where in self.measured_tips:
                continue
            self.measured_tips.add(where)
            _, _, why = self.measure(box_id, tip)
            if why:
                failures.append(why)
        return failures

    def worth_measuring(self, scene: SourceScene, skip: set[int],
                        covered_too: bool = False) -> list[tuple[int, int, int, np.ndarray]]:
        """(box id, its upward local axis and side, the tip pose on its top) of each box of ``scene`` worth measuring
        held (``held_measure.worth_measuring``), highest first."""
        ids, sizes_m, poses = box_arrays(scene.boxes)
        mb = [(e.src, e.dst) for e in scene.edges if e.kind == held_measure.MB]
        container_m = np.asarray(self.container_size, float) * self.metres_per_unit
        chosen = []
        for box_id in held_measure.worth_measuring(ids, sizes_m, poses, [b.uncertain for b in scene.boxes], mb,
                                                  container_m, skip, covered_too):
            index = int(np.flatnonzero(ids == box_id)[0])
            up_axis, up_side = up_face(poses[index])
            chosen.append((int(box_id), up_axis, up_side, held_measure.top_tip_pose(poses[index], sizes_m[index])))
        return chosen

    @staticmethod
    def perceived(scene: SourceScene, box_id: int):
        """The scene's DetectedBox of id ``box_id``."""
        return next(b for b in scene.boxes if b.id == box_id)

    def perceived_axis(self, scene: SourceScene, plan) -> int:
        """The local axis of the perceived box along which ``plan`` grasps it (a re-measured box's plan names
        its measured frame's axis)."""
        world_T_perceived = pose_to_matrix(self.perceived(scene, plan.box_id).pose)
        return int(matching_axes(pose_to_matrix(plan.box_pose), world_T_perceived)[plan.grasp_axis])

    def measure_uncertain(self, scene: SourceScene, skip: set[int], grasps: set[tuple[int, int, int]],
                          covered_too: bool = False):
        """(plan, failures, unshown) for the first box not in ``skip`` that its uncertain extent may have kept
        out and that, measured, the policy can place by none of ``grasps`` (faces); plan None when there is
        none. With ``covered_too`` boxes that perceived MB edges say something lies on are tried as well
        (``held_measure.worth_measuring``). Boxes whose top face is among ``grasps`` are not tried;
        ``unshown`` holds the (box, top axis) grasps that could not show their box (the sim refuses to lift a
        box another lies on: until the scene changes, so would the next try).

        The boxes measured and found to fit nowhere are not excluded from the scene: a box measured held does
        not change size in a fresh capture, and excluded they made the episode capture and measure them all
        again (up to ``max_scene_retries`` times) before each container opening."""
        failures, unshown = [], set()
        for box_id, up_axis, up_side, tip in self.worth_measuring(scene, skip, covered_too):
            if (box_id, up_axis, up_side) in grasps:
                continue
            plan, why, box_refused = self.measured_plan(scene.sequence, self.perceived(scene, box_id), tip, grasps)
            if plan is not None:
                return plan, failures, unshown
            if not box_refused:
                unshown.add((box_id, up_axis))
            failures.append(why)
        return None, failures, unshown

    def on_executor(self, send, *args):
        """The future that ``send(*args)`` returns, called on the executor's thread.

        rclpy's ActionClient (Jazzy 7.1) files a goal or result request as pending only after sending it: sent
        from this thread while the executor's thread takes the replies, a quick reply can arrive first and is
        dropped ("Ignoring unexpected goal response"), and the wait for it never ends.
        """
        return self.wait(self.executor.create_task(send, *args), f"{send.__name__} on the executor")

    def execute(self, plan):
        goal = ExecutePickPlace.Goal(plan=plan)
        handle = self.wait(self.on_executor(self.executor_client.send_goal_async, goal), "goal reply")
        if not handle.accepted:
            return Outcome.ERROR, "executor refused the goal", False
        outcome = self.wait(self.on_executor(handle.get_result_async), "execute_pick_place",
                            time.monotonic() + 10 * self.timeout_s)
        return outcome.result.outcome, outcome.result.message, outcome.result.failed_at_pick

    def unseen(self, records, container: int, stamp) -> list[int] | None:
        """Pick indices of ``container``'s placements in ``records`` that the container camera's frame captured
        at ``stamp`` does not show at their slots (:mod:`tapnet_policy.container_check`); None when it gave no
        height map of that container (a frame it refused), so nothing could be checked."""
        try:
            with self.phase("perceive"):
                state = self.wait_latest("container", stamp)
        except TimeoutError:
            return None
        if state.container_index != container:
            return None
        return unseen_placements(records, container, np.asarray(state.heightmap).reshape(state.length, state.width))

    def open_next_container(self, cell: CellState, k: int) -> None:
        """Swap an empty container in and make it the one that takes boxes (multi settings)."""
        cell.open_container += 1
        cell.containers_opened = cell.open_container + 1
        with self.phase("swap"):
            self.call(self.swap, SwapContainer.Request(container_index=cell.open_container), "sim/swap_container")
        self.publish_cell(cell)
        emit("container_opened", episode=k, container=cell.open_container)

    # ---- episodes --------------------------------------------------------------------------------------
    def run(self) -> list[dict]:
        while not (self.executor_client.wait_for_server(timeout_sec=1.0) and self.policy.wait_for_service(timeout_sec=1.0)):
            self.get_logger().info("waiting for execute_pick_place and get_next_pick")
        self.wait_for_recorder()
        return [self.run_episode(k) for k in range(self.episodes)]

    def wait_for_recorder(self) -> None:
        """Wait, up to ``timeout_s``, until each of ``recorded_events`` has a publisher and a subscriber.

        An event published before the recorder has matched its writer reaches the bag only from the
        writer's history, and a writer that dies first takes it along: on a loaded machine the recorder
        matched the policy 60 s late, and the policy killed after its second pick took the first two
        chosen-pick markers with it."""
        deadline = time.monotonic() + self.timeout_s
        for topic in self.recorded_events:
            while self.count_publishers(topic) < 1 or self.count_subscribers(topic) < 1:
                if time.monotonic() > deadline:
                    self.get_logger().warn(f"{topic}: nothing records it after {self.timeout_s:.0f} s; "
                                           "its messages may be missing from the bag")
                    return
                time.sleep(0.1)

    def run_episode(self, k: int) -> dict:
        start = time.monotonic()
        self.phase_s.clear()
        cell = CellState(episode=k, open_container=0, containers_opened=1, status="running")
        self.publish_cell(cell)
        self.measured.boxes, self.measured_tips = [], set()
        with self.phase("reset"):
            reset = self.call(self.reset, ResetScene.Request(episode=k, seed=self.seed * 100_003 + k,
                                                             box_count=self.box_count, generator=self.generator,
                                                             stacked=self.stacked), "sim/reset_scene")
        if not reset.success:
            raise RuntimeError(f"scene reset failed: {reset.message}")
        with self.phase("perceive"):
            truth = self.wait_latest("truth", reset.stamp)
        stamp, excluded, grasps, failures, records, retries = reset.stamp, set(), set(), [], [], 0
        max_attempts, max_plan_failures = 3 * len(truth.boxes), MAX_PLAN_FAILURES_PER_BOX * len(truth.boxes)
        attempts, plan_failures, status, unchecked, disturbed = 0, 0, "done", 0, 0
        # untaken: faces the arm cannot take where the boxes lie (check_grasps); unpicked: grasps (box, axis)
        # whose plan failed before the box left the source; grasps: those whose plan failed later. Perceived ids hold for
        # one capture, so the last two are cleared with every capture
        checked, untaken, unpicked, out_of_take = None, set(), set(), 0
        while True:
            scene = self.latest_scene(stamp)
            if not scene.boxes:
                break
            if attempts >= max_attempts or plan_failures >= max_plan_failures:
                status = f"stuck: {attempts} pick attempts, {plan_failures} grasps without a motion"
                break
            if scene.sequence != checked:
                with self.phase("check"):
                    checked, untaken = scene.sequence, self.untakeable(scene)
                out_of_take += len(untaken)
            avoided = both_faces(grasps | unpicked) | untaken
            if self.measure_held and self.measure_free_boxes:
                before = len(self.measured.boxes)
                failures += self.measure_free(scene, avoided)
                if len(self.measured.boxes) > before:
                    continue  # take the scene again with the measurements
            with self.phase("ask"):
                reply = self.ask(scene.sequence, excluded, grasps=avoided)
            if reply is None or reply.status in (Response.POLICY_ERROR, Response.STALE_SCENE, Response.INVALID_REQUEST):
                failures.append(f"policy: {reply.message if reply else 'no answer'}")
                retries += 1
                if retries > self.max_scene_retries:
                    status = f"stuck: {failures[-1]}"
                    break
                stamp = self.capture_stamp()
                continue
            plan = reply.plan
            opened = any(r[0] == cell.open_container for r in records)
            if reply.status == Response.NO_FEASIBLE_PLACEMENT and self.measure_held:
                # an empty container that takes no box: before stuck, boxes perceived covered are tried too
                plan, measure_failures, unshown = self.measure_uncertain(scene, excluded, avoided,
                                                                         covered_too=not opened)
                failures += measure_failures
                unpicked |= unshown
                if plan is not None:
                    reply.status = Response.OK
            elif self.measure_held and any((chosen := self.perceived(scene, plan.box_id)).uncertain):
                measured, why, box_refused = self.measured_plan(scene.sequence, chosen, pose_to_matrix(plan.pick_pose),
                                                                avoided)
                if measured is None:  # the box as measured fits nowhere, or this grasp could not show it
                    failures.append(why)
                    if box_refused:
                        excluded.add(plan.box_id)
                    else:
                        unpicked.add((plan.box_id, self.perceived_axis(scene, plan)))
                    continue
                plan = measured
            if reply.status == Response.NO_FEASIBLE_PLACEMENT:
                if (excluded or grasps) and retries < self.max_scene_retries:
                    retries, excluded, grasps, unpicked = retries + 1, set(), set(), set()
                    stamp = self.capture_stamp()
                    continue
                if self.target.multi and opened and not can_pick_any(scene, untaken | both_faces(unpicked)):
                    status = f"stuck: the arm can pick none of the {len(scene.boxes)} boxes left"
                    break
                if self.target.multi and opened:
                    self.open_next_container(cell, k)
                    excluded, grasps, unpicked, stamp = set(), set(), set(), self.capture_stamp()
                    continue
                status = "done" if not self.target.multi else f"stuck: {reply.message}"
                break
            with self.phase("execute"):
                outcome, message, at_pick = self.execute(plan)
            self.get_logger().info(f"episode {k}, box {plan.box_id} (state {plan.packing_state}, grasp axis "
                                   f"{plan.grasp_axis} side {plan.grasp_side}, size "
                                   f"{np.round([plan.box_size.x, plan.box_size.y, plan.box_size.z], 3).tolist()} m) "
                                   f"to container {plan.container_index} at {[int(v) for v in plan.slot_corner]} "
                                   f"extent {[int(v) for v in plan.slot_extent]}: {message}")
            if outcome == Outcome.NO_MOTION:
                plan_failures += 1
            else:
                attempts += 1
            if outcome == Outcome.PLACED:
                self.forget(plan)
                excluded, grasps, unpicked, retries = set(), set(), set(), 0
                placement = (plan.container_index, len(records), plan.packing_state,
                             tuple(int(v) for v in plan.slot_corner), tuple(int(v) for v in plan.slot_extent))
                stamp = self.capture_stamp()
                unseen = self.unseen(records + [placement], plan.container_index, stamp)
                unchecked += unseen is None
                if unseen is not None and placement[1] in unseen:  # not recorded: the model keeps the slot free
                    failures.append(f"placement unseen: box {plan.box_id} is not at its slot {placement[3]} in "
                                    f"container {plan.container_index} after '{message}'")
                    emit("placement_unseen", episode=k, box=plan.box_id, container=plan.container_index)
                else:
                    records.append(placement)
                    cell.placements.append(PlacedBox(container_index=plan.container_index,
                                                     packing_state=plan.packing_state, corner=list(plan.slot_corner),
                                                     extent=list(plan.slot_extent), size=plan.box_size,
                                                     pick_index=placement[1]))
                    self.publish_cell(cell)
                    emit("placed", episode=k, pick=len(records), box=plan.box_id, container=plan.container_index,
                         decision_ms=round(reply.decision_ms, 2))
                if lost := [pick for pick in unseen or () if pick != placement[1]]:
                    disturbed += 1
                    failures.append(f"container {plan.container_index} disturbed: the boxes of picks {lost} are no "
                                    "longer at their slots")
                    emit("container_disturbed", episode=k, container=plan.container_index, picks=lost)
                    if not self.target.multi:
                        status = f"stuck: {failures[-1]}"
                        break
                    self.open_next_container(cell, k)  # its model is wrong: pack nothing more on it
                    stamp = self.capture_stamp()
                continue
            else:
                failures.append(message)
                emit("pick_failed", episode=k, box=plan.box_id, reason=message)
                if outcome in GRASP_FAILED:
                    (unpicked if at_pick else grasps).add((plan.box_id, self.perceived_axis(scene, plan)))
                    continue
                self.forget(plan)
                if outcome in BOX_REFUSED:
                    excluded.add(plan.box_id)
                    continue
                excluded, grasps, unpicked = set(), set(), set()
            stamp = self.capture_stamp()
        cell.done, cell.status = True, status
        self.publish_cell(cell)
        final_stamp = self.capture_stamp()
        with self.phase("perceive"):
            final_truth = self.wait_latest("truth", final_stamp)
        # sizes and locations of the same message, so that they pair up box by box
        _, final_sizes_m, _ = box_arrays(final_truth.boxes)
        true_units = sizes_in_units(final_sizes_m, self.metres_per_unit)
        locations = np.asarray(final_truth.location)
        result = episode.episode_result(records, locations, cell.containers_opened, self.container_size, true_units,
                                        self.target.multi)
        result.update(episode=k, status=status, attempts=attempts, plan_failures=plan_failures,
                      faces_out_of_take=out_of_take, failures=failures, containers_disturbed=disturbed,
                      placements_unchecked=unchecked,
                      packed_in_truth=int((locations >= 0).sum()), left_in_source=int((locations == -1).sum()),
                      dropped=int((locations == -2).sum()), wall_s=round(time.monotonic() - start, 2))
        if self.out_dir:
            png = os.path.join(self.out_dir, f"episode_{k:03d}.png")
            with self.phase("render"):
                episode.render_episode(records, cell.containers_opened, self.container_size, png,
                                       f"episode {k}: C = {result['C']:.3f}, N_t = {result['N_t']}")
            result["png"] = png
        result["phase_s"] = {name: round(seconds, 2) for name, seconds in self.phase_s.items()}
        emit("episode_done", **result)
        return result


def spin_until_shutdown(executor) -> None:
    """Spin ``executor`` until the context shuts down: the shutdown at the end of a run raises in the spinning
    thread, and printed there it read as a crash at the end of every orchestrator log."""
    try:
        executor.spin()
    except ExternalShutdownException:
        pass


def main(args=None):
    rclpy.init(args=args)
    node = OrchestratorNode()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=spin_until_shutdown, args=(executor,), daemon=True)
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
