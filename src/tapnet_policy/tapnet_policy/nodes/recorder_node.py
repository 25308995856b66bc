"""Recorder node: every topic of ``topics`` into an MCAP ROS 2 bag at ``path`` (``bag.BagWriter``).

``topics`` entries are ``name|package/msg/Type|kind`` with kind ``latched``, ``sensor``, ``reliable`` (a camera at reliable QoS) or ``default``; the
subscription uses the matching QoS and takes the serialized bytes as they are. SIGINT or SIGTERM
drains what is still in flight (``DRAIN_QUIET_S``) and closes the bag, so it is readable and complete
after an interrupted run.
"""
from __future__ import annotations

import importlib
import signal
import threading
import time
from pathlib import Path

import rclpy
from ament_index_python.packages import get_package_share_directory
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from tapnet_perception.nodes.convert import LATCHED, RELIABLE_SENSOR, SENSOR

from .bag import BagWriter, typestore_with

QOS = {"latched": QoSProfile(depth=100, history=LATCHED.history, reliability=LATCHED.reliability,
                             durability=LATCHED.durability),
       "sensor": SENSOR, "reliable": QoSProfile(depth=100, history=RELIABLE_SENSOR.history,
                                                 reliability=RELIABLE_SENSOR.reliability,
                                                 durability=RELIABLE_SENSOR.durability),
       "default": 10}
"""What the recorder subscribes with. Latched topics keep one message for late joiners, but the recorder
must take every one: with a history of one, a message that arrived while the recorder was still writing
the previous was overwritten in its queue (a loaded test run lost 2 of 8 chosen-pick markers). Reliable
cameras likewise: both cameras' frames come in bursts, and a queue of five lost a colour frame while
the recorder wrote megabyte images."""


DRAIN_QUIET_S, DRAIN_LIMIT_S = 1.0, 10.0
"""On SIGINT the recorder keeps taking messages until none has come for this long (at most the limit):
reliable deliveries of camera frames lagged the recorder's clock by seconds while it wrote megabyte
images, and a recorder that closed at once lost the last of them (3 of 9 camera infos in one run)."""


def message_class(msgtype: str):
    """``pkg/msg/Name`` to its Python class."""
    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class RecorderNode(Node):

    def __init__(self):
        super().__init__("recorder")
        path = self.declare_parameter("path", "cell_bag").value
        topics = self.declare_parameter("topics", ["cell_state|tapnet_interfaces/msg/CellState|latched"]).value
        store = typestore_with({"tapnet_interfaces": Path(get_package_share_directory("tapnet_interfaces")) / "msg"})
        self.bag = BagWriter(path, store)
        for entry in topics:
            topic, msgtype, kind = entry.split("|")
            self.bag.add_topic(topic, msgtype, kind)
            self.create_subscription(message_class(msgtype), topic, lambda data, t=topic: self.on_message(t, data),
                                     QOS[kind], raw=True)
        self.last_message = time.monotonic()
        self.get_logger().info(f"recording {len(topics)} topics to {path}")

    def on_message(self, topic: str, data: bytes):
        self.bag.write(topic, self.get_clock().now().nanoseconds, data)
        self.last_message = time.monotonic()

    def drain(self, quiet_s: float = DRAIN_QUIET_S, limit_s: float = DRAIN_LIMIT_S) -> None:
        """Take what is still on its way until nothing has come for ``quiet_s`` (at most ``limit_s``)."""
        end = time.monotonic() + limit_s
        self.last_message = time.monotonic()
        while time.monotonic() < end and time.monotonic() - self.last_message < quiet_s:
            rclpy.spin_once(self, timeout_sec=0.05)

    def close(self):
        self.bag.close()
        self.get_logger().info(f"bag closed with {self.bag.count} messages")


def main(args=None):
    # SIGINT and SIGTERM stop the recording, not rclpy: the node drains what is in flight first.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = RecorderNode()
    try:
        while not stop.is_set():
            rclpy.spin_once(node, timeout_sec=0.1)
        node.drain()
    except ExternalShutdownException:
        pass
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
