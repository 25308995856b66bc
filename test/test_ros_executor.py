"""The real motion executor against the real sim node: a pick canceled while the box is held, and the goal
after it, which must not carry that box off to its own slot."""
import subprocess
import sys
import time

import pytest

import ros_support


@pytest.fixture(scope="module")
def canceled(tmp_path_factory):
    return ros_support.run_probe(__file__, tmp_path_factory, timeout_s=150)[1]


def test_executor__a_pick_canceled_while_holding_stops_with_the_box_in_the_cup(canceled):
    assert canceled["plan_status"] == 0, canceled
    assert canceled["canceled_in"] in ("lift", "transfer")
    assert canceled["first_status"] == "canceled" and canceled["first_message"].startswith("canceled: ")
    assert canceled["held_after_cancel"] is True


def test_executor__the_next_goal_is_refused_until_the_vacuum_is_vented(canceled):
    assert canceled["second_success"] is False and canceled["second_outcome"] == canceled["ERROR"]
    assert "the vacuum holds a box" in canceled["second_message"]
    assert canceled["held_after_vent"] is False


def probe_main(out: str) -> None:
    """Sim node, motion executor (plan mode) and policy node; a 3-box scene perceived as the sim has it."""
    import signal

    import rclpy
    from rclpy.action import ActionClient
    from action_msgs.msg import GoalStatus
    from std_msgs.msg import Bool
    from std_srvs.srv import SetBool
    from tapnet_interfaces.action import ExecutePickPlace
    from tapnet_interfaces.msg import CellState, GroundTruth, SourceScene
    from tapnet_interfaces.srv import CheckGrasps, GetNextPick, ResetScene
    from tapnet_perception.nodes.convert import LATCHED

    env = ros_support.ros_env()
    nodes = [subprocess.Popen([sys.executable, "-m", module, "--ros-args", "-p", "prefer_egl:=false"]
                              if module.endswith("sim_node") else [sys.executable, "-m", module], env=env)
             for module in ("tapnet_sim.nodes.sim_node", "tapnet_motion.nodes.executor_node",
                            "tapnet_policy.nodes.policy_node")]
    rclpy.init()
    node = rclpy.create_node("executor_probe")
    latest = {}
    node.create_subscription(GroundTruth, "sim/ground_truth", lambda m: latest.__setitem__("truth", m), LATCHED)
    node.create_subscription(Bool, "sim/vacuum_held", lambda m: latest.__setitem__("held", m.data), LATCHED)

    ask = ros_support.asking(node)

    def call(client, request):  # every service called here answers a question or does the same again
        assert client.wait_for_service(timeout_sec=60), client.srv_name
        return ask(client, request)

    def held_becomes(value) -> bool:
        deadline = time.monotonic() + 10
        while latest.get("held") is not value and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        return latest.get("held")

    try:
        reset = call(node.create_client(ResetScene, "sim/reset_scene"),
                     ResetScene.Request(episode=0, seed=11, box_count=3, stacked=False))
        assert reset.success, reset.message
        while "truth" not in latest:
            rclpy.spin_once(node, timeout_sec=0.1)
        scene = SourceScene(sequence=1, boxes=list(latest["truth"].boxes))
        node.create_publisher(SourceScene, "source_scene", LATCHED).publish(scene)
        node.create_publisher(CellState, "cell_state", LATCHED).publish(CellState(status="running"))
        ids = [b.id for b in scene.boxes]  # laid out axis-aligned: a top grasp is along local Z
        policy = node.create_client(GetNextPick, "get_next_pick")
        for _ in range(300):  # until the policy holds the latched scene and cell state (STALE_SCENE, POLICY_ERROR)
            reply = call(policy, GetNextPick.Request(scene_sequence=1, only_box_id=-1, exclude_grasp_box_ids=ids + ids,
                                                     exclude_grasp_axes=[0] * len(ids) + [1] * len(ids)))
            if reply.status not in (GetNextPick.Response.STALE_SCENE, GetNextPick.Response.POLICY_ERROR):
                break
            time.sleep(0.1)
        seen = {"plan_status": int(reply.status), "ERROR": int(ExecutePickPlace.Result.ERROR)}
        check = node.create_client(CheckGrasps, "check_grasps")
        for _ in range(300):  # until the executor holds the scene and a joint state
            if call(check, CheckGrasps.Request(scene_sequence=1)).success:
                break
            time.sleep(0.1)
        executor = ActionClient(node, ExecutePickPlace, "execute_pick_place")
        assert executor.wait_for_server(timeout_sec=60)
        phases = []
        handle = None

        def on_feedback(msg):
            phases.append(msg.feedback.phase)
            if msg.feedback.phase in ("lift", "transfer") and "canceled_in" not in seen:
                seen["canceled_in"] = msg.feedback.phase
                handle.cancel_goal_async()

        sent = executor.send_goal_async(ExecutePickPlace.Goal(plan=reply.plan), feedback_callback=on_feedback)
        rclpy.spin_until_future_complete(node, sent, timeout_sec=30)
        handle = sent.result()
        outcome = handle.get_result_async()
        rclpy.spin_until_future_complete(node, outcome, timeout_sec=90)
        seen["first_status"] = "canceled" if outcome.result().status == GoalStatus.STATUS_CANCELED else "other"
        seen["first_message"] = outcome.result().result.message
        seen["held_after_cancel"] = held_becomes(True)
        again = executor.send_goal_async(ExecutePickPlace.Goal(plan=reply.plan))
        rclpy.spin_until_future_complete(node, again, timeout_sec=30)
        outcome = again.result().get_result_async()
        rclpy.spin_until_future_complete(node, outcome, timeout_sec=90)
        result = outcome.result().result
        seen.update(second_success=result.success, second_outcome=int(result.outcome), second_message=result.message)
        call(node.create_client(SetBool, "sim/suction"), SetBool.Request(data=False))
        seen["held_after_vent"] = held_becomes(False)
        ros_support.report_probe(seen)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        for process in nodes:
            process.send_signal(signal.SIGINT)
            process.wait(timeout=20)


if __name__ == "__main__" and sys.argv[1] == "probe":
    probe_main(sys.argv[2])
