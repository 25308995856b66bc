"""A ROS 2 bag (MCAP) written with ``rosbags``: message definitions from the Jazzy store plus our .msg
files, QoS metadata of each topic (latched topics are transient local), messages as serialized CDR.

Readable by ``ros2 bag play``, Foxglove and ``rosbags.rosbag2.Reader``. No ROS import: the recorder node
hands over serialized bytes.
"""
from __future__ import annotations

from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

BAG_VERSION = 9
"""rosbag2 metadata version written (Jazzy reads 9)."""
_INFINITE = QosTime(sec=2147483647, nsec=4294967295)
_ZERO = QosTime(sec=0, nsec=0)


def typestore_with(msg_dirs: dict[str, Path]):
    """The Jazzy type store plus every ``<package>/msg/*.msg`` under ``msg_dirs`` (package -> msg folder)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for package, folder in msg_dirs.items():
        for path in sorted(Path(folder).glob("*.msg")):
            types.update(get_types_from_msg(path.read_text(), f"{package}/msg/{path.stem}"))
    store.register(types)
    return store


def typestore_of(reader):
    """The Jazzy type store plus the message definitions an open bag ``reader`` carries (our own types among
    them), to deserialize what it holds without a built workspace."""
    store = get_typestore(Stores.ROS2_JAZZY)
    for connection in reader.connections:
        store.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
    return store


def qos(kind: str) -> Qos:
    """The offered QoS of a topic kind: 'latched' (reliable, transient local, depth 1), 'sensor' (best effort,
    depth 5), 'reliable' (reliable, volatile, depth 5) or 'default' (reliable, volatile, depth 10)."""
    reliability = QosReliability.BEST_EFFORT if kind == "sensor" else QosReliability.RELIABLE
    durability = QosDurability.TRANSIENT_LOCAL if kind == "latched" else QosDurability.VOLATILE
    depth = {"latched": 1, "sensor": 5, "reliable": 5}.get(kind, 10)
    return Qos(QosHistory.KEEP_LAST, depth, reliability, durability, _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC,
               _INFINITE, False)


def kind_of(offered: Qos) -> str:
    """The topic kind whose :func:`qos` is ``offered`` (the inverse, for a bag recorded here)."""
    for kind in ("latched", "sensor", "reliable", "default"):
        if qos(kind) == offered:
            return kind
    raise ValueError(f"QoS {offered} is none of the recorder's topic kinds")


class BagWriter:
    """An open MCAP bag at ``path`` (a new folder) with one connection per topic."""

    def __init__(self, path: str, typestore):
        self.typestore = typestore
        self.writer = Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.connections = {}
        self.count = 0

    def add_topic(self, topic: str, msgtype: str, kind: str) -> None:
        self.connections[topic] = self.writer.add_connection(topic, msgtype, typestore=self.typestore,
                                                             offered_qos_profiles=[qos(kind)])

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        self.writer.write(self.connections[topic], timestamp_ns, data)
        self.count += 1

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
