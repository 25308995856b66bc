"""``tapnet-bag-play``: a recorded bag goes back on the wire, message for message, with its recorded QoS.

The round trip is real: a bag written by our ``BagWriter`` is played by the player node and recorded
again by the recorder node, both real processes on real DDS in a loopback-only namespace, and the two
bags are compared message by message.
"""
from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ros_support  # noqa: E402

TOPICS = [("cell_state", "tapnet_interfaces/msg/CellState", "latched"),
          ("joint_states", "sensor_msgs/msg/JointState", "default"),
          ("camera/image", "sensor_msgs/msg/Image", "reliable"),
          ("camera/depth", "sensor_msgs/msg/Image", "sensor")]


def write_bag(path: Path) -> dict[str, list[bytes]]:
    """A small bag of every kind of topic the cell records; returns what it holds."""
    from ament_index_python.packages import get_package_share_directory
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Image, JointState
    from tapnet_interfaces.msg import CellState
    from tapnet_policy.nodes.bag import BagWriter, typestore_with

    store = typestore_with({"tapnet_interfaces": Path(get_package_share_directory("tapnet_interfaces")) / "msg"})
    bag = BagWriter(str(path), store)
    for topic, msgtype, kind in TOPICS:
        bag.add_topic(topic, msgtype, kind)
    held = {topic: [] for topic, _, _ in TOPICS}
    for i in range(12):
        t = 1_000_000_000 + i * 20_000_000
        messages = {"joint_states": JointState(name=["shoulder", "elbow"], position=[0.1 * i, -0.2 * i])}
        if i % 4 == 0:
            messages["cell_state"] = CellState(status=f"running {i}")
        if i % 3 == 0:
            messages["camera/image"] = Image(height=4, width=4, encoding="mono8", step=4, data=bytes(range(i, i + 16)))
            messages["camera/depth"] = Image(height=2, width=2, encoding="16UC1", step=4, data=bytes(range(i, i + 8)))
        for topic, msg in messages.items():
            data = serialize_message(msg)
            bag.write(topic, t, data)
            held[topic].append(data)
    bag.close()
    return held


def read_bag(path: Path) -> dict[str, list]:
    """The messages of each topic, decoded. Compared decoded, not as bytes: DDS pads a payload to a
    multiple of 4 bytes, so a message that went through the wire can end in up to 3 more zeros."""
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader
    from tapnet_policy.nodes.recorder_node import message_class

    out = {}
    with Reader(path) as reader:
        for connection, _, data in reader.messages():
            msg = deserialize_message(bytes(data), message_class(connection.msgtype))
            out.setdefault(connection.topic, []).append(msg)
    return out


@pytest.fixture(scope="module")
def round_trip(tmp_path_factory):
    return ros_support.run_probe(__file__, tmp_path_factory, timeout_s=120)


def test_bag_play__replayed_bag_records_again_message_for_message_in_order(round_trip):
    out, seen = round_trip
    assert seen["player_exit"] == 0 and seen["recorder_exit"] == 0
    original, again = read_bag(out / "original"), read_bag(out / "again")
    assert {t: len(m) for t, m in original.items()} == {"cell_state": 3, "joint_states": 12, "camera/image": 4,
                                                         "camera/depth": 4}
    assert again == original


def test_bag_play__topics_keep_their_recorded_history_and_durability_and_are_offered_reliable(round_trip):
    """Reliable so that a reliable reader (the cell's perception reads its cameras so) matches a topic
    the recorder took best effort; a best-effort reader (the recorder on camera/depth) matches too."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    from rosbags.rosbag2 import Reader
    from tapnet_policy.nodes.bag_player_node import playback_qos

    out, _ = round_trip
    with Reader(out / "original") as reader:
        qos = {c.topic: playback_qos(c) for c in reader.connections}
    assert qos["cell_state"].durability == DurabilityPolicy.TRANSIENT_LOCAL and qos["cell_state"].depth == 1
    assert qos["joint_states"].durability == DurabilityPolicy.VOLATILE and qos["joint_states"].depth == 10
    assert qos["camera/depth"].depth == 5
    assert {q.reliability for q in qos.values()} == {ReliabilityPolicy.RELIABLE}


def test_bag_play__bad_bag_or_topic_exits_2_naming_it(round_trip, tmp_path, capsys):
    from tapnet_policy.nodes import bag_player_node

    out, _ = round_trip
    assert bag_player_node.main([str(tmp_path / "missing")]) == 2
    assert "not a readable ROS 2 bag" in capsys.readouterr().err
    assert bag_player_node.main([str(out / "original"), "--topics", "cell_state", "nope"]) == 2
    assert "has no topic 'nope'; it holds ['camera/depth', 'camera/image', 'cell_state', 'joint_states']" in capsys.readouterr().err


def probe_main(out: str) -> None:
    """Write a bag, start a recorder on its topics, play the bag into it, stop the recorder."""
    held = write_bag(Path(out) / "original")
    env = ros_support.ros_env()
    topics = ",".join(f"{t}|{m}|{k}" for t, m, k in TOPICS)
    recorder = subprocess.Popen([sys.executable, "-m", "tapnet_policy.nodes.recorder_node", "--ros-args",
                                 "-p", f"path:={out}/again", "-p", f"topics:=[{topics}]"], env=env)
    try:
        player = subprocess.run([sys.executable, "-m", "tapnet_policy.nodes.bag_player_node", f"{out}/original",
                                 "--rate", "2", "--wait-for-subscribers", "60", "--linger", "2"],
                                env=env, timeout=90)
    finally:
        recorder.send_signal(signal.SIGINT)
        recorder_exit = recorder.wait(timeout=20)
    ros_support.report_probe({"player_exit": player.returncode, "recorder_exit": recorder_exit,
                              "held": {t: len(m) for t, m in held.items()}})


if __name__ == "__main__" and sys.argv[1] == "probe":
    probe_main(sys.argv[2])
