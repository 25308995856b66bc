"""tapnet_interfaces over real rclpy: a GetNextPick service and an ExecutePickPlace action across two
processes in a loopback-only network namespace, and a message through CDR serialization.

The two-process exchange runs once per module: pytest starts ``python test_ros_interfaces.py client``
inside a fresh namespace (``ros_support``); that process starts ``... serve`` beside it (a stand-in cell
node), makes its calls and prints what it got as one JSON line, which the tests below check.
"""
from __future__ import annotations

import importlib.util
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ros_support  # noqa: E402  (this folder is no package)

CURRENT_SEQUENCE = 12
"""The scene sequence the stand-in policy considers current."""
METRES_PER_UNIT = 0.01
PHASES = ("approach", "grasp", "lift", "transfer", "place", "release", "retreat")
PHASE_S = 0.05
"""How long the stand-in arm spends in each phase, seconds."""
RESULT_PREFIX = "EXCHANGE "
TIMEOUT_S = 10.0


@pytest.fixture(scope="module")
def interfaces():
    """Skip, saying how to build it, when tapnet_interfaces is not installed in this environment."""
    if importlib.util.find_spec("tapnet_interfaces") is None:
        pytest.skip("tapnet_interfaces is not built: run `.venv/bin/python tools/ros_setup.py` (part of make setup)")


@pytest.fixture(scope="module")
def exchange(interfaces, tmp_path_factory):
    """What the client process saw of the stand-in cell: a dict from its JSON line."""
    ros_support.require_loopback_namespace()
    done = ros_support.run_in_loopback([sys.executable, __file__, "client"], timeout_s=60,
                                       ROS_LOG_DIR=str(tmp_path_factory.mktemp("ros_log")))
    lines = [line for line in done.stdout.splitlines() if line.startswith(RESULT_PREFIX)]
    assert done.returncode == 0 and lines, f"client failed ({done.returncode}):\n{done.stdout}\n{done.stderr[-4000:]}"
    return json.loads(lines[-1][len(RESULT_PREFIX):])


def test_ros_interfaces__get_next_pick_any_box_returns_plan(exchange):
    response = exchange["any"]
    assert response["status"] == 0 and response["message"] == ""
    plan = response["plan"]
    assert (plan["box_id"], plan["packing_state"], plan["grasp_axis"], plan["grasp_side"]) == (7, 3, 1, -1)
    assert plan["pick_position"] == pytest.approx([0.5, -0.2, 0.31])
    assert plan["place_orientation"] == pytest.approx([0.0, 1.0, 0.0, 0.0])
    assert plan["container_index"] == 1
    assert plan["ems"] == [10, 0, 0, 90, 100, 100, 1]
    assert plan["score"] == pytest.approx(0.75)
    assert response["decision_ms"] >= 0.0


def test_ros_interfaces__get_next_pick_held_box_uses_measured_size(exchange):
    plan = exchange["held"]["plan"]
    assert exchange["held"]["status"] == 0
    assert plan["box_id"] == 4
    assert plan["ems"][3:6] == [30, 20, 15]


@pytest.mark.parametrize("case, status, needle", [("stale", 2, "sequence 11"), ("invalid", 3, "measured_size")])
def test_ros_interfaces__get_next_pick_refusals_carry_status_and_reason(exchange, case, status, needle):
    assert exchange[case]["status"] == status
    assert needle in exchange[case]["message"]


def test_ros_interfaces__execute_pick_place_streams_every_phase_then_succeeds(exchange):
    run = exchange["execute"]
    assert [phase for phase, _ in run["feedback"]] == list(PHASES)
    assert [progress for _, progress in run["feedback"]] == pytest.approx([(i + 1) / 7 for i in range(7)])
    assert run["status"] == "SUCCEEDED" and run["success"] and run["message"] == "placed"
    assert run["placed_position"] == pytest.approx([0.1, 0.6, 0.25])


def test_ros_interfaces__execute_pick_place_cancel_stops_before_the_last_phase(exchange):
    run = exchange["cancel"]
    assert run["cancel_accepted"]
    assert run["status"] == "CANCELED" and not run["success"]
    assert 1 <= len(run["feedback"]) < len(PHASES)
    assert run["message"].startswith("canceled before ")


def test_ros_interfaces__messages_survive_cdr_serialization(interfaces):
    from rclpy.serialization import deserialize_message, serialize_message
    from tapnet_interfaces.msg import ContainerState, PrecedenceEdge, SourceScene

    scene = SourceScene(sequence=5)
    scene.header.frame_id = "world"
    scene.boxes = [_detected_box(3, (0.3, 0.2, 0.15))]
    scene.edges = [PrecedenceEdge(kind=PrecedenceEdge.XAB, src=3, dst=8, side=-1)]
    back = deserialize_message(serialize_message(scene), SourceScene)
    assert back == scene
    assert list(back.boxes[0].uncertain) == [False, True, False]
    assert back.edges[0].kind == 1 and back.edges[0].side == -1

    state = ContainerState(container_index=1, metres_per_unit=METRES_PER_UNIT, length=2, width=3, height=4,
                           heightmap=[0, 1, 2, 3, 4, 5])
    back = deserialize_message(serialize_message(state), ContainerState)
    assert list(back.heightmap) == [0, 1, 2, 3, 4, 5] and back.width == 3


# ---- the two processes of the exchange (run with `python test_ros_interfaces.py serve|client`) ----

def _detected_box(box_id, size_m):
    from tapnet_interfaces.msg import DetectedBox

    box = DetectedBox(id=box_id, uncertain=[False, True, False], confidence=0.5)
    box.size.x, box.size.y, box.size.z = size_m
    box.pose.position.x = 0.4
    return box


def _pose(position, orientation=(0.0, 1.0, 0.0, 0.0)):
    from geometry_msgs.msg import Pose

    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = position
    q = pose.orientation
    q.x, q.y, q.z, q.w = orientation
    return pose


def _stand_in_plan(box_id, size_m=(0.9, 1.0, 1.0)):
    """The stand-in policy's answer: fixed choices, an EMS as large as the box in grid units."""
    from tapnet_interfaces.msg import EMS, PickPlan

    extent = [round(s / METRES_PER_UNIT) for s in size_m]
    return PickPlan(box_id=box_id, packing_state=3, grasp_axis=1, grasp_side=-1,
                    pick_pose=_pose((0.5, -0.2, 0.31)), place_pose=_pose((0.1, 0.6, 0.3)), container_index=1,
                    ems=EMS(x=10, y=0, z=0, length=extent[0], width=extent[1], height=extent[2], container_index=1),
                    score=0.75)


def serve() -> None:
    """A stand-in cell node: GetNextPick against a fixed scene, ExecutePickPlace walking through PHASES."""
    import rclpy
    from rclpy.action import ActionServer, CancelResponse
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
    from rclpy.node import Node
    from tapnet_interfaces.action import ExecutePickPlace
    from tapnet_interfaces.srv import GetNextPick

    class StandInCell(Node):
        def __init__(self):
            super().__init__("stand_in_cell")
            group = ReentrantCallbackGroup()
            self.create_service(GetNextPick, "get_next_pick", self.on_get_next_pick, callback_group=group)
            self.action_server = ActionServer(self, ExecutePickPlace, "execute_pick_place", self.on_execute,
                                              cancel_callback=lambda _: CancelResponse.ACCEPT,
                                              callback_group=group)

        def on_get_next_pick(self, request, response):
            start = time.perf_counter()
            size = request.measured_size
            if request.scene_sequence != CURRENT_SEQUENCE:
                response.status = GetNextPick.Response.STALE_SCENE
                response.message = f"scene sequence {request.scene_sequence} is not {CURRENT_SEQUENCE}"
            elif request.only_box_id >= 0 and min(size.x, size.y, size.z) <= 0.0:
                response.status = GetNextPick.Response.INVALID_REQUEST
                response.message = "only_box_id needs a positive measured_size"
            elif request.only_box_id >= 0:
                response.plan = _stand_in_plan(request.only_box_id, (size.x, size.y, size.z))
            else:
                response.plan = _stand_in_plan(7)
            response.decision_ms = (time.perf_counter() - start) * 1e3
            return response

        def on_execute(self, goal_handle):
            result = ExecutePickPlace.Result()
            for i, phase in enumerate(PHASES):
                if goal_handle.is_cancel_requested:
                    goal_handle.canceled()
                    result.message = f"canceled before {phase}"
                    return result
                goal_handle.publish_feedback(ExecutePickPlace.Feedback(phase=phase, progress=(i + 1) / len(PHASES)))
                time.sleep(PHASE_S)
            goal_handle.succeed()
            place = goal_handle.request.plan.place_pose.position
            result.success, result.message = True, "placed"
            result.placed_pose = _pose((place.x, place.y, place.z - 0.05))
            return result

    rclpy.init()
    node = StandInCell()
    try:
        rclpy.spin(node, executor=MultiThreadedExecutor())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _spin_until(node, future, what):
    import rclpy

    rclpy.spin_until_future_complete(node, future, timeout_sec=TIMEOUT_S)
    if not future.done():
        raise TimeoutError(f"no {what} within {TIMEOUT_S} s")
    return future.result()


def _plan_fields(plan):
    p, q, e = plan.pick_pose.position, plan.place_pose.orientation, plan.ems
    return {"box_id": plan.box_id, "packing_state": plan.packing_state, "grasp_axis": plan.grasp_axis,
            "grasp_side": plan.grasp_side, "pick_position": [p.x, p.y, p.z], "place_orientation": [q.x, q.y, q.z, q.w],
            "container_index": plan.container_index, "score": plan.score,
            "ems": [e.x, e.y, e.z, e.length, e.width, e.height, e.container_index]}


def _ask(node, client, scene_sequence, only_box_id=-1, measured_size=(0.0, 0.0, 0.0)):
    from tapnet_interfaces.srv import GetNextPick

    request = GetNextPick.Request(scene_sequence=scene_sequence, only_box_id=only_box_id)
    request.measured_size.x, request.measured_size.y, request.measured_size.z = measured_size
    response = ros_support.asking(node, TIMEOUT_S)(client, request)
    return {"status": response.status, "message": response.message, "plan": _plan_fields(response.plan),
            "decision_ms": response.decision_ms}


def _execute(node, action_client, cancel_after_first_feedback):
    import rclpy
    from action_msgs.msg import GoalStatus
    from tapnet_interfaces.action import ExecutePickPlace

    feedback = []
    goal = ExecutePickPlace.Goal(plan=_stand_in_plan(7))
    handle = _spin_until(node, action_client.send_goal_async(
        goal, feedback_callback=lambda m: feedback.append((m.feedback.phase, m.feedback.progress))), "goal reply")
    assert handle.accepted
    run = {}
    if cancel_after_first_feedback:
        deadline = time.monotonic() + TIMEOUT_S
        while not feedback and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        run["cancel_accepted"] = len(_spin_until(node, handle.cancel_goal_async(), "cancel reply").goals_canceling) == 1
    outcome = _spin_until(node, handle.get_result_async(), "action result")
    names = {GoalStatus.STATUS_SUCCEEDED: "SUCCEEDED", GoalStatus.STATUS_CANCELED: "CANCELED",
             GoalStatus.STATUS_ABORTED: "ABORTED"}
    placed = outcome.result.placed_pose.position
    run.update(status=names.get(outcome.status, str(outcome.status)), success=outcome.result.success,
               message=outcome.result.message, feedback=feedback, placed_position=[placed.x, placed.y, placed.z])
    return run


def client() -> None:
    """Start the stand-in cell beside this process, call it, print one JSON line of what came back."""
    assert ros_support.in_loopback_namespace(), "the exchange must run in a loopback-only namespace"
    import rclpy
    from rclpy.action import ActionClient
    from tapnet_interfaces.action import ExecutePickPlace
    from tapnet_interfaces.srv import GetNextPick

    server = subprocess.Popen([sys.executable, __file__, "serve"], stdout=subprocess.DEVNULL)
    rclpy.init()
    node = rclpy.create_node("stand_in_client")
    try:
        service = node.create_client(GetNextPick, "get_next_pick")
        actions = ActionClient(node, ExecutePickPlace, "execute_pick_place")
        if not (service.wait_for_service(timeout_sec=TIMEOUT_S) and actions.wait_for_server(timeout_sec=TIMEOUT_S)):
            raise TimeoutError("the stand-in cell did not come up")
        seen = {"any": _ask(node, service, CURRENT_SEQUENCE),
                "held": _ask(node, service, CURRENT_SEQUENCE, 4, (0.30, 0.20, 0.15)),
                "stale": _ask(node, service, CURRENT_SEQUENCE - 1),
                "invalid": _ask(node, service, CURRENT_SEQUENCE, 4),
                "execute": _execute(node, actions, cancel_after_first_feedback=False),
                "cancel": _execute(node, actions, cancel_after_first_feedback=True)}
        print(RESULT_PREFIX + json.dumps(seen), flush=True)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=5)
        except subprocess.TimeoutExpired:
            server.kill()


if __name__ == "__main__":
    {"serve": serve, "client": client}[sys.argv[1]]()
