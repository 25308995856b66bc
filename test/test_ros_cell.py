"""The real node graph end to end (``tapnet-cell``) in a loopback-only namespace: an episode in truth
perception and teleport motion with the policy node killed mid-episode and restarted, read back from its
bag; a short soak; an episode of RGBD perception and planned motion with every camera frame in its bag;
GetNextPick refusing a malformed request; the recorder surviving SIGINT.
"""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ros_support  # noqa: E402

BOXES = 4


@pytest.fixture(scope="module")
def cell_run(tmp_path_factory):
    """summary.json of a 2-episode run whose policy node is SIGKILLed after the 2nd placement."""
    ros_support.require_ros_graph()
    out = tmp_path_factory.mktemp("cell")
    done = ros_support.run_in_loopback(
        [sys.executable, "-m", "tapnet_policy.nodes.launch_cell", "--soak", "2", "--boxes", str(BOXES), "--seed", "3",
         "--perception", "truth", "--motion", "teleport", "--fault", "kill-policy@2", "--out", str(out),
         "--timeout", "150"], timeout_s=170, ROS_LOG_DIR=str(out / "ros_log"))
    assert done.returncode == 0, f"{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return out, json.loads((out / "summary.json").read_text())


def test_ros_cell__episodes_pack_every_box_once_despite_a_policy_restart(cell_run):
    _, summary = cell_run
    assert summary["restarts"]["policy"] == 1
    assert [e["status"] for e in summary["episodes"]] == ["done", "done"]
    for episode in summary["episodes"]:
        # a box that tumbled out of the source area while dropping is out of reach ('dropped')
        assert episode["total"] == BOXES and episode["packed"] == BOXES - episode["dropped"] >= BOXES - 1
        assert episode["packed_in_truth"] == episode["packed"] and episode["left_in_source"] == 0
        assert 0.0 < episode["C"] <= 1.0 and episode["N_t"] >= 1
        # the container camera saw every placement at its slot (a box it missed would not be recorded)
        assert episode["placements_unchecked"] == episode["containers_disturbed"] == 0
        assert not [f for f in episode["failures"] if f.startswith("placement unseen")]
        # the policy's own time for each placement's decision, the restarted node's too
        times = episode["decision_ms"]
        assert times["count"] == episode["packed"] and 0 < times["p50"] <= times["p95"] <= times["max"]
    assert summary["decision_ms"]["count"] == sum(e["packed"] for e in summary["episodes"])
    assert summary["modes"]["perception"] == "truth" and summary["modes"]["motion"] == "teleport"
    memory = summary["memory_mb"]
    assert set(memory["growth_pct"]) == set(summary["restarts"]) | {"cell_orchestrator"}
    assert memory["max_growth_pct"] == max(memory["growth_pct"].values())
    # the injected kill is a restart, not a crash
    assert summary["crashes"] == {name: 0 for name in summary["restarts"]}


def test_ros_cell__bag_reads_back_with_types_counts_and_contents(cell_run):
    from rosbags.rosbag2 import Reader
    from tapnet_policy.nodes.bag import typestore_of

    out, summary = cell_run
    packed = [e["packed"] for e in summary["episodes"]]
    with Reader(out / "bag") as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert types["cell_state"] == "tapnet_interfaces/msg/CellState"
        assert types["source_camera/depth/image_raw"] == "sensor_msgs/msg/Image"
        # one chosen pick per packed box at least (a box that tumbled out while dropping is never picked)
        assert counts["source_scene"] >= BOXES and counts["chosen_pick/markers"] >= sum(packed), (counts, packed)
        store = typestore_of(reader)
        last = None
        for connection, _, raw in reader.messages([c for c in reader.connections if c.topic == "cell_state"]):
            last = store.deserialize_cdr(raw, connection.msgtype)
        latched = [c for c in reader.connections if c.topic == "cell_state"][0].ext.offered_qos_profiles[0]
    assert last.done and last.episode == 1 and len(last.placements) == packed[-1]
    assert latched.durability.name == "TRANSIENT_LOCAL"


def test_ros_cell__png_per_episode(cell_run):
    out, summary = cell_run
    assert all(Path(e["png"]).stat().st_size > 1000 for e in summary["episodes"])


@pytest.fixture(scope="module")
def planned_run(tmp_path_factory):
    """summary.json, bag counts and the (camera, level) of each /diagnostics status of a 5-box episode of the
    whole product, RGBD perception and planned motion, whose sim drops the source depth of its 3rd frame."""
    ros_support.require_ros_graph()
    from rosbags.rosbag2 import Reader
    from tapnet_policy.nodes.bag import typestore_of

    out = tmp_path_factory.mktemp("planned")
    done = ros_support.run_in_loopback(
        [sys.executable, "-m", "tapnet_policy.nodes.launch_cell", "--episodes", "1", "--boxes", "5", "--seed", "3",
         "--perception", "rgbd", "--motion", "plan", "--policy", "tapnet++", "--fault", "drop-depth@3",
         "--out", str(out), "--timeout", "200"],
        timeout_s=230, ROS_LOG_DIR=str(out / "ros_log"))
    assert done.returncode == 0, f"{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    with Reader(out / "bag") as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        store, statuses = typestore_of(reader), []
        for connection, _, raw in reader.messages([c for c in reader.connections if c.topic == "/diagnostics"]):
            statuses += [(s.hardware_id, int(s.level)) for s in store.deserialize_cdr(raw, connection.msgtype).status]
    return json.loads((out / "summary.json").read_text())["episodes"][0], counts, statuses


def test_ros_cell__planned_motion_packs_the_boxes_into_slots_beside_the_walls(planned_run):
    episode, _, _ = planned_run
    # the arm lowers each box into its slot (the first one into the corner of two walls) and lets go
    assert episode["status"] == "done" and episode["packed"] == episode["total"] - episode["dropped"] >= 4
    assert episode["packed_in_truth"] == episode["packed"] and 0.0 < episode["C"] <= 1.0
    assert episode["placements_unchecked"] == 0


def test_ros_cell__bag_keeps_every_camera_frame(planned_run):
    episode, counts, statuses = planned_run
    frames = [counts[f"{camera}_camera/{kind}"] for camera in ("source", "container")
              for kind in ("color/image_raw", "depth/image_raw", "camera_info")]
    # one capture after each placement at least; each capture's six messages all recorded
    assert len(set(frames)) == 1 and frames[0] >= episode["packed"] + 1
    # each camera frame perceived has its status on /diagnostics (tapnet_perception.nodes.frame_status); the
    # frame the sim publishes when it starts may go out before the recorder takes the cameras, and its
    # statuses, published once it is perceived, after the recorder takes /diagnostics: one more at most
    for camera in ("source_camera", "container_camera"):
        assert episode["packed"] + 1 <= [c for c, _ in statuses].count(camera) <= frames[0] + 1, camera


def test_ros_cell__a_dropped_depth_frame_is_refused_and_captured_again(planned_run):
    # the source node refuses the frame without depth (ERROR) and publishes no scene for it, so the episode
    # goes on with the next capture: an empty scene for it would have ended the episode as done
    episode, _, statuses = planned_run
    assert statuses.count(("source_camera", 2)) == 1
    assert {level for camera, level in statuses if camera == "container_camera"} <= {0, 1}
    assert episode["status"] == "done" and episode["left_in_source"] == 0


@pytest.fixture(scope="module")
def probe(tmp_path_factory):
    return ros_support.run_probe(__file__, tmp_path_factory, timeout_s=90)


def test_ros_cell__get_next_pick_plans_a_box_of_the_scene(probe):
    _, seen = probe
    assert seen["ok"]["status"] == 0 and seen["ok"]["box_id"] in (0, 1, 2)
    assert all(0 <= c for c in seen["ok"]["slot_corner"]) and seen["ok"]["slot_corner"][2] == 0


def test_ros_cell__a_held_box_is_planned_with_its_measured_size_and_pose(probe):
    _, seen = probe
    held = seen["held"]
    assert (held["status"], held["box_id"], held["grasp_axis"]) == (0, 2, 2)
    assert held["size"] == pytest.approx([0.12, 0.1, 0.06])
    assert sorted(held["extent"]) == [15, 25, 30]  # 6 cm is 15 units of 4 mm; it keeps its top up
    assert held["pick_z"] == pytest.approx(0.83)  # the grasped face: the measured centre + 3 cm


def test_ros_cell__excluded_grasps_are_not_planned(probe):
    _, seen = probe
    side = seen["no_top_grasps"]
    assert side["status"] == 0 and side["box_id"] in (0, 1) and side["grasp_axis"] in (0, 1)
    assert seen["all_excluded"]["status"] == 1 and "3 excluded" in seen["all_excluded"]["message"]
    minus_x = seen["only_minus_x"]
    assert (minus_x["status"], minus_x["grasp_axis"], minus_x["grasp_side"]) == (0, 0, -1)


def test_ros_cell__the_executor_lists_the_faces_the_arm_cannot_take(probe):
    _, seen = probe
    check = seen["check"]
    assert check["success"], check["message"]
    faces = {(box, axis, side): why for box, axis, side, why in check["faces"]}
    for box in range(3):   # on the table in the middle of the source area: the top in reach, the bottom not
        assert (box, 2, 1) not in faces
        assert "faces down" in faces[(box, 2, -1)]
    assert len(faces) < 18
    assert not seen["check_stale"]["success"] and "scene 7 asked, 1 held" in seen["check_stale"]["message"]


def test_grasp_exclusions__faces_the_arm_cannot_take_are_left_out_face_by_face():
    ros_support.require_ros_modules()
    from tapnet_policy.nodes.orchestrator_node import both_faces, grasp_exclusions, untakeable_faces

    faces = untakeable_faces([4, 4, 4, 5], [2, 0, 0, 1], [-1, 1, -1, 1])
    assert faces == {(4, 2, -1), (4, 0, 1), (4, 0, -1), (5, 1, 1)}
    assert grasp_exclusions(faces | both_faces({(6, 2)})) == {
        "exclude_grasp_box_ids": [4, 4, 4, 5, 6, 6], "exclude_grasp_axes": [0, 0, 2, 1, 2, 2],
        "exclude_grasp_sides": [-1, 1, -1, 1, -1, 1]}


def test_can_pick_any__a_new_container_helps_only_a_box_the_arm_can_still_pick_by_some_face():
    ros_support.require_ros_modules()
    import numpy as np
    from tapnet_interfaces.msg import SourceScene
    from tapnet_perception.nodes.convert import detected_box
    from tapnet_policy.nodes.orchestrator_node import both_faces, can_pick_any

    scene = SourceScene(boxes=[detected_box(i, (0.1, 0.1, 0.1), np.eye(4)) for i in (3, 8)])
    every_face_of_3 = both_faces({(3, 0), (3, 1), (3, 2)})
    assert can_pick_any(scene, every_face_of_3 | both_faces({(8, 0), (8, 2)}))
    assert can_pick_any(scene, every_face_of_3 | both_faces({(8, 0), (8, 2)}) | {(8, 1, 1)})
    assert not can_pick_any(scene, every_face_of_3 | both_faces({(8, 0), (8, 1), (8, 2)}))


@pytest.mark.parametrize("case, status", [("stale", 2), ("unknown_box", 3), ("bad_size", 3), ("bad_pose", 3),
                                          ("unpaired_grasps", 3), ("unpaired_sides", 3)])
def test_ros_cell__malformed_or_stale_requests_get_an_error_status(probe, case, status):
    _, seen = probe
    assert seen[case]["status"] == status and seen[case]["message"]


def test_ros_cell__recorder_bag_is_readable_after_sigint(probe):
    from rosbags.rosbag2 import Reader

    out, seen = probe
    with Reader(out / "bag") as reader:
        assert {c.topic: c.msgcount for c in reader.connections}["cell_state"] == 1
    assert seen["recorder_exit"] == 0


def probe_main(out: str) -> None:
    """Policy, motion executor and recorder nodes beside a stand-in cell publishing a 3-box scene; ask, then
    SIGINT the recorder."""
    import signal

    import numpy as np
    import rclpy
    from tapnet_interfaces.msg import CellState, SourceScene
    from sensor_msgs.msg import JointState
    from tapnet_interfaces.srv import CheckGrasps, GetNextPick
    from tapnet_perception.nodes.convert import LATCHED, detected_box
    from tapnet_sim.config import RobotConfig
    from tapnet_sim.robot import JOINT_NAMES

    env = ros_support.ros_env()
    policy = subprocess.Popen([sys.executable, "-m", "tapnet_policy.nodes.policy_node"], env=env)
    recorder = subprocess.Popen([sys.executable, "-m", "tapnet_policy.nodes.recorder_node", "--ros-args", "-p",
                                 f"path:={out}/bag"], env=env)
    motion = subprocess.Popen([sys.executable, "-m", "tapnet_motion.nodes.executor_node"], env=env)
    rclpy.init()
    node = rclpy.create_node("probe")
    try:
        scene = SourceScene(sequence=1)
        for i in range(3):
            pose = np.eye(4)
            pose[:3, 3] = (0.15 * i - 0.15, -0.47, 0.75 + 0.04)
            scene.boxes.append(detected_box(i, (0.12, 0.1, 0.08), pose))
        node.create_publisher(SourceScene, "source_scene", LATCHED).publish(scene)
        node.create_publisher(CellState, "cell_state", LATCHED).publish(CellState(status="running"))
        joints = node.create_publisher(JointState, "joint_states", 10)
        joints.publish(JointState(name=list(JOINT_NAMES), position=list(RobotConfig().home_q_rad)))
        client = node.create_client(GetNextPick, "get_next_pick")
        assert client.wait_for_service(timeout_sec=60)
        time.sleep(1.0)

        answer = ros_support.asking(node)

        def ask(**fields):
            r = answer(client, GetNextPick.Request(scene_sequence=fields.pop("sequence", 1), **fields))
            return {"status": r.status, "message": r.message, "box_id": r.plan.box_id,
                    "slot_corner": [int(v) for v in r.plan.slot_corner], "grasp_axis": r.plan.grasp_axis,
                    "grasp_side": r.plan.grasp_side}

        check = node.create_client(CheckGrasps, "check_grasps")
        assert check.wait_for_service(timeout_sec=60)

        def faces_out_of_take(sequence):
            for _ in range(100):  # until the executor holds the scene and a joint state
                joints.publish(JointState(name=list(JOINT_NAMES), position=list(RobotConfig().home_q_rad)))
                r = answer(check, CheckGrasps.Request(scene_sequence=sequence))
                if r.success or sequence != 1:
                    break
                time.sleep(0.1)
            return {"success": r.success, "message": r.message,
                    "faces": [[int(b), int(a), int(s), why] for b, a, s, why in zip(r.box_ids, r.axes, r.sides, r.reasons)]}

        seen = {"check": faces_out_of_take(1), "check_stale": faces_out_of_take(7), "ok": ask(), "stale": ask(sequence=7), "unknown_box": ask(only_box_id=42),
                "unpaired_grasps": ask(exclude_grasp_box_ids=[0, 1], exclude_grasp_axes=[2]),
                # no box by its top: the cup takes one by a side face; box 2 not at all
                "no_top_grasps": ask(exclude_box_ids=[2], exclude_grasp_box_ids=[0, 1], exclude_grasp_axes=[2, 2]),
                # every face but the -X side faces: the cup takes one of those
                "only_minus_x": ask(exclude_grasp_box_ids=[0, 0, 0, 1, 1, 1, 2, 2, 2],
                                    exclude_grasp_axes=[0, 1, 2] * 3, exclude_grasp_sides=[1, 0, 0] * 3),
                "unpaired_sides": ask(exclude_grasp_box_ids=[0, 1], exclude_grasp_axes=[2, 2], exclude_grasp_sides=[1]),
                "all_excluded": ask(exclude_grasp_box_ids=[0, 0, 0, 1, 1, 1, 2, 2, 2],
                                    exclude_grasp_axes=[0, 1, 2] * 3)}
        bad = answer(client, GetNextPick.Request(scene_sequence=1, only_box_id=1))
        seen["bad_size"] = {"status": bad.status, "message": bad.message}
        # box 2 re-measured while held from the top: 6 cm tall, not 8; its frame's Z points down the grasp axis
        held = GetNextPick.Request(scene_sequence=1, only_box_id=2)
        held.measured_size.x, held.measured_size.y, held.measured_size.z = 0.12, 0.1, 0.06
        held.measured_pose.position.x, held.measured_pose.position.y, held.measured_pose.position.z = 0.15, -0.47, 0.8
        held.measured_pose.orientation.x, held.measured_pose.orientation.w = 1.0, 0.0  # 180 degrees about x
        reply = answer(client, held)
        plan = reply.plan
        seen["held"] = {"status": reply.status, "box_id": plan.box_id, "grasp_axis": plan.grasp_axis,
                        "size": [plan.box_size.x, plan.box_size.y, plan.box_size.z],
                        "extent": [int(v) for v in plan.slot_extent],
                        "pick_z": plan.pick_pose.position.z}
        held.measured_pose.orientation.x = 0.0
        reply = answer(client, held)
        seen["bad_pose"] = {"status": reply.status, "message": reply.message}
        time.sleep(0.5)
        recorder.send_signal(signal.SIGINT)
        seen["recorder_exit"] = recorder.wait(timeout=20)
        ros_support.report_probe(seen)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        for process in (policy, motion, recorder):  # the recorder is still running where the probe failed early
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        try:
            for process in (policy, motion):
                process.wait(timeout=20)
        finally:
            ros_support.stop([policy, motion, recorder])  # one left running keeps the probe's pipe open


if __name__ == "__main__" and sys.argv[1] == "probe":
    probe_main(sys.argv[2])


def test_tapnet_cell__refuses_to_start_over_an_earlier_bag(tmp_path, capsys):
    from tapnet_policy.nodes import launch_cell
    (tmp_path / "bag").mkdir()
    assert launch_cell.run(launch_cell.parse_args(["--out", str(tmp_path)])) == 2
    assert "exists from an earlier run" in capsys.readouterr().err
    assert not (tmp_path / "logs").exists()


def test_cell_bench__runs_each_policy_on_the_same_scenes_and_tabulates_them(tmp_path):
    ros_support.require_ros_graph()
    done = ros_support.run_in_loopback(
        [sys.executable, "-m", "tapnet_policy.nodes.cell_bench", "--episodes", "1", "--boxes", "3", "--seed", "5",
         "--policies", "greedy-ems", "lowest-top", "--perception", "truth", "--out", str(tmp_path),
         "--timeout", "120"], timeout_s=300, ROS_LOG_DIR=str(tmp_path / "ros_log"))
    assert done.returncode == 0, f"{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert list(summary["policies"]) == ["greedy-ems", "lowest-top"]
    runs = {spec: json.loads((tmp_path / spec / "summary.json").read_text()) for spec in summary["policies"]}
    for spec, s in summary["policies"].items():
        episode = runs[spec]["episodes"][0]
        assert runs[spec]["modes"]["policy"] == spec and s["episodes"] == 1
        assert s["C"] == {"mean": round(episode["C"], 4), "sem": 0.0, "n": 1}
        assert s["packed"]["mean"] == episode["packed"] >= 2
        assert s["decision_ms"] == runs[spec]["decision_ms"] and s["decision_ms"]["count"] == episode["packed"]
    assert "| greedy-ems |" in done.stdout and "decision ms p50 / p95" in done.stdout and "| lowest-top |" in done.stdout


def test_tapnet_cell__sigint_stops_every_node_and_keeps_the_finished_episodes(tmp_path):
    """Ctrl-C on a running cell: exit 130, no node left running, summary.json with what was done."""
    import os
    import signal
    import uuid

    ros_support.require_ros_graph()
    mark = uuid.uuid4().hex
    launcher = subprocess.Popen(
        ros_support.wrapped([sys.executable, "-m", "tapnet_policy.nodes.launch_cell", "--episodes", "30", "--boxes", "3",
                             "--seed", "2", "--perception", "truth", "--motion", "teleport", "--out", str(tmp_path)]),
        env=ros_support.ros_env(**{ros_support.GUARD: "1"}, TAPNET_TEST_MARK=mark, ROS_LOG_DIR=str(tmp_path / "ros_log")),
        stdout=subprocess.PIPE, text=True)
    try:
        for line in launcher.stdout:
            if line.startswith("episode 0:"):
                break
        launcher.send_signal(signal.SIGINT)
        assert launcher.wait(timeout=120) == 130  # each node gets up to 15 s to stop; a loaded machine needs them
    finally:
        if launcher.poll() is None:
            launcher.kill()

    def marked(pid: str) -> bool:
        try:
            return f"TAPNET_TEST_MARK={mark}".encode() in Path(f"/proc/{pid}/environ").read_bytes()
        except OSError:
            return False
    assert [pid for pid in os.listdir("/proc") if pid.isdigit() and marked(pid)] == []
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["error"] == "interrupted (SIGINT)" and 1 <= len(summary["episodes"]) < 30


def test_ros_cell__rgbd_episode_remeasures_held_boxes_and_packs_what_it_planned(tmp_path):
    """RGBD perception: picked boxes with an uncertain extent are measured held before they are placed,
    so the planned volumes are the true ones (give or take rounding up to whole grid units); with
    ``--measure-free`` every free box is measured before the policy decides, and those left in the source
    are perceived as measured from then on."""
    ros_support.require_ros_graph()
    done = ros_support.run_in_loopback(
        [sys.executable, "-m", "tapnet_policy.nodes.launch_cell", "--episodes", "1", "--boxes", "6", "--seed", "1",
         "--perception", "rgbd", "--motion", "teleport", "--measure-free", "--out", str(tmp_path), "--timeout", "200"],
        timeout_s=240, ROS_LOG_DIR=str(tmp_path / "ros_log"))
    assert done.returncode == 0, f"{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    summary = json.loads((tmp_path / "summary.json").read_text())
    episode = summary["episodes"][0]
    assert summary["modes"]["measure_held"] is True and summary["modes"]["measure_free"] is True
    assert episode["phase_s"].get("measure", 0.0) > 0.0
    assert episode["packed"] == episode["packed_in_truth"] == episode["total"] - episode["dropped"] >= 5
    assert 0.0 < episode["C"] <= episode["C_planned"] < episode["C"] + 0.03
    # boxes measured held and left in the source come back in later scenes as measured, certain
    as_measured = [box for scene, measured in scenes_with_measurements(tmp_path / "bag") for box in scene.boxes
                   if not any(box.uncertain) and any(same_box(box, m) for m in measured)]
    assert len(as_measured) >= 3


def scenes_with_measurements(bag: Path):
    """(SourceScene, the MeasuredBoxes boxes of the revision it applied) of every scene in ``bag``.

    Revisions are gathered first: the recorder may receive a scene before the MeasuredBoxes message it
    applied (two publishers), so the bag's order says nothing about which came first."""
    from rosbags.rosbag2 import Reader
    from tapnet_policy.nodes.bag import typestore_of

    with Reader(bag) as reader:
        store = typestore_of(reader)
        messages = lambda topic: [store.deserialize_cdr(raw, c.msgtype)  # noqa: E731
                                  for c, _, raw in reader.messages([c for c in reader.connections if c.topic == topic])]
        revisions = {0: [], **{msg.revision: list(msg.boxes) for msg in messages("measured_boxes")}}
        scenes = messages("source_scene")
    missing = sorted({scene.measurements_revision for scene in scenes} - set(revisions))
    assert not missing, f"scenes applied MeasuredBoxes revisions {missing} that the bag does not hold"
    return [(scene, revisions[scene.measurements_revision]) for scene in scenes]


def same_box(a, b) -> bool:
    """Whether two DetectedBox messages (rosbags) have the same size and position."""
    fields = lambda box: [box.size.x, box.size.y, box.size.z, box.pose.position.x, box.pose.position.y,  # noqa: E731
                          box.pose.position.z]
    return bool(np.allclose(fields(a), fields(b), atol=1e-6))


def test_tapnet_cell__refuses_an_unknown_policy_before_starting_anything(tmp_path, capsys):
    from tapnet_policy.nodes import launch_cell
    assert launch_cell.run(launch_cell.parse_args(["--out", str(tmp_path), "--policy", "tapnet+++"])) == 2
    assert "--policy 'tapnet+++'" in capsys.readouterr().err
    assert not (tmp_path / "logs").exists()


def test_tapnet_cell__stops_with_the_reason_when_a_node_crash_loops(tmp_path):
    """A node that dies at every start (here a parameter of the wrong type) is not restarted forever: the
    cell stops, exits 1, and summary.json names the node and its last log line."""
    ros_support.require_ros_graph()
    params = tmp_path / "cell.yaml"
    config = (Path(__file__).resolve().parents[1] / "config" / "cell.yaml").read_text()
    wall = "    source_wall_top_z: 1.0 "  # the policy node's
    assert config.count(wall) == 1
    params.write_text(config.replace(wall, "    source_wall_top_z: not-a-height "))
    done = ros_support.run_in_loopback(
        [sys.executable, "-m", "tapnet_policy.nodes.launch_cell", "--episodes", "1", "--boxes", "3",
         "--perception", "truth", "--motion", "teleport", "--params", str(params), "--out", str(tmp_path / "run"),
         "--timeout", "200"], timeout_s=240, ROS_LOG_DIR=str(tmp_path / "ros_log"))
    assert done.returncode == 1, f"{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["error"].startswith("node policy exited 5 times within 60 s"), summary["error"]
    assert "source_wall_top_z" in summary["error"] and summary["episodes"] == []


def test_node_parameters__later_files_override_earlier_ones_as_in_the_node_command_line():
    from tapnet_policy.nodes.launch_cell import node_argv, node_parameters

    config = Path(__file__).resolve().parents[1] / "config"
    files = [str(config / "cell.yaml"), str(config / "far-wall-margin.yaml")]
    policy = node_parameters(files, "policy")
    assert policy["container_size_units"] == [100, 99, 100]  # the margin file's
    assert policy["placement_clearance_m"] == 0.004  # cell.yaml's, untouched
    assert node_parameters(files[:1], "policy")["container_size_units"] == [100, 100, 100]
    argv = node_argv("tapnet_policy.nodes.policy_node", files, {"seed": 3})
    assert argv[argv.index("--ros-args"):] == ["--ros-args", "--params-file", files[0], "--params-file", files[1],
                                                "-p", "seed:=3"]


def test_parse_faults__known_faults_by_count_and_a_clear_error_for_others(tmp_path, capsys):
    from tapnet_policy.nodes.launch_cell import parse_args, parse_faults, run

    assert parse_faults("kill-policy@2,drop-depth@3,drop-depth@7") == {"kill-policy": [2], "drop-depth": [3, 7]}
    assert parse_faults("") == {"kill-policy": [], "drop-depth": []}
    for bad in ("kill-sim@1", "drop-depth@0", "drop-depth"):
        with pytest.raises(ValueError, match=f"--fault '{bad}'"):
            parse_faults(bad)
    # the cell refuses an unknown fault before it starts a node (it used to ignore it)
    assert run(parse_args(["--out", str(tmp_path / "cell"), "--fault", "kill-sim@1"])) == 2
    assert "kill-sim@1" in capsys.readouterr().err and not (tmp_path / "cell").exists()
