"""``tapnet-bag-play BAG``: publish a recorded ROS 2 bag again, our stand-in for ``ros2 bag play``.

The Jazzy wheels have no ros2cli or rosbag2, so a recorded cell run could be read (``rosbags``) but
not put back on the wire. This node does that: one publisher per recorded topic with the history
and durability the topic was recorded with (a latched topic stays transient local, so a node started
late still gets its last message), the serialized CDR bytes as they were recorded (no decode, so any
type installed here plays), at the recorded pace scaled by ``--rate``. Every topic is offered
reliable: a reliable writer matches reliable and best-effort readers alike, while a best-effort one
matches no reliable reader, and the cell's perception nodes read their cameras reliably
(``config/cell.yaml``) while a bag recorded elsewhere may hold them best effort. Feeding a recorded run
to a node under test (the policy service, perception on recorded camera frames, Foxglove or RViz) is
what it is for.

``--wait-for-subscribers S`` holds the start until every played topic has a subscriber (at most ``S``
seconds), so a recorder or a test started beside it misses nothing; ``--linger`` keeps the node up
after the last message, for reliable deliveries to finish and latched topics to reach late joiners.
"""
from __future__ import annotations

import argparse
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosDurability
from rosbags.rosbag2 import Reader, ReaderError

from .recorder_node import message_class


SETTLE_S = 0.5
"""Pause between every topic having a subscriber and the first message. A publisher counts a
subscriber as soon as it has discovered it, a moment before the subscriber has discovered the
publisher, and the subscriber drops what arrives in that moment (a test lost the first two of 12
messages that way)."""


def _parse_args(argv):
    p = argparse.ArgumentParser(prog="tapnet-bag-play", description=__doc__.split("\n")[0])
    p.add_argument("bag", help="bag folder (metadata.yaml and the MCAP file)")
    p.add_argument("--topics", nargs="+", help="play only these topics (default: all)")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1)")
    p.add_argument("--wait-for-subscribers", type=float, default=0.0, metavar="S",
                   help="wait up to S seconds until every played topic has a subscriber")
    p.add_argument("--linger", type=float, default=1.0, metavar="S",
                   help="seconds to stay up after the last message (default 1)")
    args, ros_args = p.parse_known_args(argv)
    if not args.rate > 0:
        p.error(f"--rate must be positive, got {args.rate}")
    return args, ros_args


def playback_qos(connection):
    """The rclpy QoS a recorded topic is played with: the depth and durability of its first offered
    profile (volatile, depth 10 when the bag names none), always reliable (see the module docstring)."""
    profiles = connection.ext.offered_qos_profiles
    depth, latched = (max(1, profiles[0].depth), profiles[0].durability == QosDurability.TRANSIENT_LOCAL) \
        if profiles else (10, False)
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _open(path: str, topics):
    """The reader and its connections to play; ``ValueError`` names a bad bag, topic or type."""
    try:
        reader = Reader(path)
        reader.open()
    except (ReaderError, OSError) as e:
        raise ValueError(f"{path}: not a readable ROS 2 bag ({e})") from e
    known = {c.topic: c for c in reader.connections}
    missing = sorted(set(topics or []) - set(known))
    if missing:
        reader.close()
        raise ValueError(f"{path}: has no topic {missing[0]!r}; it holds {sorted(known)}")
    chosen = [known[t] for t in (topics or sorted(known))]
    for c in chosen:
        try:
            message_class(c.msgtype)
        except (ImportError, AttributeError) as e:
            reader.close()
            raise ValueError(f"{path}: topic {c.topic!r} holds {c.msgtype}, which is not installed here") from e
    return reader, chosen


def play(node, reader, connections, rate: float, wait_s: float) -> int:
    """Publish ``connections``' messages at the recorded pace / ``rate``; returns how many."""
    publishers = {c.id: node.create_publisher(message_class(c.msgtype), c.topic, playback_qos(c))
                  for c in connections}
    deadline = time.monotonic() + wait_s
    while wait_s > 0 and time.monotonic() < deadline:
        if all(p.get_subscription_count() > 0 for p in publishers.values()):
            time.sleep(SETTLE_S)
            break
        time.sleep(0.05)
    start, first, count = time.monotonic(), None, 0
    for connection, timestamp, data in reader.messages(connections=connections):
        first = timestamp if first is None else first
        delay = (timestamp - first) / 1e9 / rate - (time.monotonic() - start)
        if delay > 0:
            time.sleep(delay)
        publishers[connection.id].publish(bytes(data))
        count += 1
    return count


def main(argv=None) -> int:
    args, ros_args = _parse_args(sys.argv[1:] if argv is None else argv)
    try:
        reader, connections = _open(args.bag, args.topics)
    except ValueError as e:
        print(f"tapnet-bag-play: error: {e}", file=sys.stderr)
        return 2
    rclpy.init(args=ros_args)
    node = rclpy.create_node("bag_player")
    try:
        count = play(node, reader, connections, args.rate, args.wait_for_subscribers)
        node.get_logger().info(f"played {count} messages on {len(connections)} topics from {args.bag}")
        time.sleep(args.linger)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        reader.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
