"""Recorder node: every topic of ``topics`` into an MCAP ROS 2 bag at ``path`` (``bag.BagWriter``).

``topics`` entries are ``name|package/msg/Type|kind`` with kind ``latched``, ``sensor``, ``reliable`` (a camera at reliable QoS) or ``default``; the
subscription uses the matching QoS and takes the serialized bytes as they are. SIGINT (or any shutdown)
closes the bag, so it is readable after an interrupted run.
"""
from __future__ import annotations

import importlib
from pathlib import Path

import rclpy
from ament_index_python.packages import get_package_share_directory
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile
from tapnet_perception.nodes.convert import LATCHED, RELIABLE_SENSOR, SENSOR

from .bag import BagWriter, typestore_with

QOS = {"latched": QoSProfile(depth=100, history=LATCHED.history, reliability=LATCHED.reliability,
                             durability=LATCHED.durability),
       "sensor": SENSOR, "reliable": RELIABLE_SENSOR, "default": 10}
"""What the recorder subscribes with. Latched topics keep one message for late joiners, but the recorder
must take every one: with a history of one, a message that arrived while the recorder was still writing
the previous was overwritten in its queue (a loaded test run lost 2 of 8 chosen-pick markers)."""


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
        self.get_logger().info(f"recording {len(topics)} topics to {path}")

    def on_message(self, topic: str, data: bytes):
        self.bag.write(topic, self.get_clock().now().nanoseconds, data)

    def close(self):
        self.bag.close()
        self.get_logger().info(f"bag closed with {self.bag.count} messages")


def main(args=None):
    rclpy.init(args=args)
    node = RecorderNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
