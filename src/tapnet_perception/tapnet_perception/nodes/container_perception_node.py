"""Container perception node: the container camera in, a latched ``ContainerState`` (height map and EMS in
grid units) and its MarkerArray out.

Subscribes ``container_camera/{depth,color}/image_raw`` and ``container_camera/camera_info`` (sensor-data
QoS), the latched ``container_camera/pose`` and ``cell_state`` (which container is open). Publishes
``container_state`` and ``container_state/markers`` (one column a grid cell group), and each frame's
outcome on ``/diagnostics`` (:mod:`.frame_status`): a refused frame publishes no state.
"""
from __future__ import annotations

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image
from tapnet_interfaces.msg import EMS, CellState, ContainerState
from visualization_msgs.msg import MarkerArray

from ..container_perception import ContainerGrid, container_ems
from ..rgbd import RgbdFrame
from .convert import LATCHED, image_qos, image_to_array, pose_to_matrix, stamp_ns
from .frame_status import CAMERAS, TOPIC, frame_status
from .markers import box_markers

MARKER_CELLS = 10
"""Height-map markers show one column per MARKER_CELLS x MARKER_CELLS cells (the block's highest cell)."""


class ContainerPerceptionNode(Node):

    def __init__(self):
        super().__init__("container_perception")
        corner = self.declare_parameter("container_min_corner", [-0.2, 0.32, 0.76]).value
        size = self.declare_parameter("container_size_units", [100, 100, 100]).value
        self.support_z = self.declare_parameter("support_z", 0.75).value
        world_T_container = np.eye(4)
        world_T_container[:3, 3] = corner
        self.grid = ContainerGrid(world_T_container, tuple(int(v) for v in size),
                                  self.declare_parameter("metres_per_unit", 0.004).value)
        self.open_container = 0
        self.sequence = 0
        self.world_T_camera = None
        camera_qos = image_qos(self.declare_parameter("image_qos", "sensor").value)
        self.frames: dict[str, dict[int, object]] = {"color": {}, "depth": {}, "info": {}}
        self.state_pub = self.create_publisher(ContainerState, "container_state", LATCHED)
        self.marker_pub = self.create_publisher(MarkerArray, "container_state/markers", LATCHED)
        self.status_pub = self.create_publisher(DiagnosticArray, TOPIC, 10)
        self.create_subscription(Image, "container_camera/color/image_raw", lambda m: self.on_frame("color", m), camera_qos)
        self.create_subscription(Image, "container_camera/depth/image_raw", lambda m: self.on_frame("depth", m), camera_qos)
        self.create_subscription(CameraInfo, "container_camera/camera_info", lambda m: self.on_frame("info", m), camera_qos)
        self.create_subscription(PoseStamped, "container_camera/pose", self.on_camera_pose, LATCHED)
        self.create_subscription(CellState, "cell_state", self.on_cell_state, LATCHED)

    def on_camera_pose(self, msg: PoseStamped):
        self.world_T_camera = pose_to_matrix(msg.pose)

    def on_cell_state(self, msg: CellState):
        self.open_container = msg.open_container

    def on_frame(self, kind: str, msg):
        stamp = stamp_ns(msg.header.stamp)
        self.frames[kind] = {t: m for t, m in self.frames[kind].items() if t >= stamp - 10_000_000_000}
        self.frames[kind][stamp] = msg
        if self.world_T_camera is None or not all(stamp in self.frames[k] for k in self.frames):
            return
        color, depth, info = (self.frames[k].pop(stamp) for k in ("color", "depth", "info"))
        frame = RgbdFrame(color=image_to_array(color), depth=image_to_array(depth),
                          K=np.array(info.k, float).reshape(3, 3), world_T_camera=self.world_T_camera,
                          support_z=self.support_z)
        view, ems = container_ems(frame, self.grid)
        used = view.heightmap is not None
        if not used:
            self.get_logger().error(f"container frame {stamp} refused: {view.status}")
        self.status_pub.publish(frame_status(CAMERAS["container"], depth.header, view.status, used,
                                             container=self.open_container))
        if used:
            self.publish_state(depth.header, view.heightmap, ems)

    def publish_state(self, header, heightmap: np.ndarray, ems: np.ndarray):
        self.sequence += 1
        length, width, height = self.grid.inner_size_units
        state = ContainerState(header=header, sequence=self.sequence, container_index=self.open_container,
                               metres_per_unit=float(self.grid.metres_per_unit), length=length, width=width,
                               height=height, heightmap=heightmap.astype(np.int32).flatten().tolist())
        state.header.frame_id = "world"
        state.ems = [EMS(x=int(e[0]), y=int(e[1]), z=int(e[2]), length=int(e[3]), width=int(e[4]), height=int(e[5]),
                         container_index=self.open_container) for e in ems]
        self.state_pub.publish(state)
        self.marker_pub.publish(box_markers(state.header, "container_heightmap", self.columns(heightmap), 0.5))

    def columns(self, heightmap: np.ndarray):
        """``(id, size, world_T_box)`` of one column per block of cells, as tall as its highest cell."""
        unit, step = self.grid.metres_per_unit, MARKER_CELLS
        out = []
        for i in range(0, heightmap.shape[0], step):
            for j in range(0, heightmap.shape[1], step):
                top = int(heightmap[i:i + step, j:j + step].max())
                if top <= 0:
                    continue
                pose = self.grid.world_T_container.copy()
                pose[:3, 3] += np.array([i + step / 2, j + step / 2, top / 2]) * unit
                out.append((len(out), np.array([step, step, top]) * unit, pose))
        return out


def main(args=None):
    rclpy.init(args=args)
    node = ContainerPerceptionNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
