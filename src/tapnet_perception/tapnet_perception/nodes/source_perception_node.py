"""Source perception node: the source camera (or, in ``truth`` mode, the simulator's ground truth) in,
a latched ``SourceScene`` (boxes and precedence) and its MarkerArray out.

Subscribes ``source_camera/{color,depth}/image_raw``, ``source_camera/camera_info`` (sensor-data QoS) and
the latched ``source_camera/pose`` (world_T_camera, OpenCV frame: there is no tf2 wheel), or
``sim/ground_truth`` when ``mode`` is ``truth``; and the latched ``measured_boxes``, the boxes the cell
measured held, which replace the detections showing their tops (``measured_boxes.with_measurements``; in
rgbd mode: truth needs none). Publishes ``source_scene`` and ``source_scene/markers``; a new measurement
republishes the last frame's scene with it. Each camera frame's outcome goes to ``/diagnostics``
(:mod:`.frame_status`); a frame perception refuses publishes no scene, so the last good one stays latched:
an empty scene would say the source is empty.
"""
from __future__ import annotations

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image
from tapnet_interfaces.msg import GroundTruth, MeasuredBoxes, SourceScene
from visualization_msgs.msg import MarkerArray

from ..measured_boxes import with_measurements
from ..oriented_precedence import OrientedPrecedenceConfig, extract_oriented_precedence
from ..precedence import edges
from ..rgbd import RgbdFrame
from ..source_perception import over_area, perceive_source
from .convert import LATCHED, image_qos, box_arrays, detected_box, edges_to_msgs, image_to_array, \
    pose_to_matrix, stamp_ns
from .frame_status import CAMERAS, TOPIC, frame_status
from .markers import box_markers

SOURCE = -1
"""GroundTruth.location of a box still in the source area."""


class SourcePerceptionNode(Node):

    def __init__(self):
        super().__init__("source_perception")
        self.mode = self.declare_parameter("mode", "rgbd").value
        self.support_z = self.declare_parameter("support_z", 0.75).value
        clearance = self.declare_parameter("gripper_clearance_m", OrientedPrecedenceConfig.gripper_clearance_m).value
        self.precedence_config = OrientedPrecedenceConfig(gripper_clearance_m=clearance)
        self.area_min_xy = np.asarray(self.declare_parameter("area_min_xy", [-0.35, -0.74]).value, float)
        self.area_max_xy = np.asarray(self.declare_parameter("area_max_xy", [0.35, -0.18]).value, float)
        self.sequence = 0
        camera_qos = image_qos(self.declare_parameter("image_qos", "sensor").value)
        self.frames: dict[str, dict[int, object]] = {"color": {}, "depth": {}, "info": {}}
        self.world_T_camera = None
        self.measured = MeasuredBoxes()
        self.last_frame = None
        """(header, boxes) of the last camera frame, as detected: a new measurement is applied to it."""
        self.scene_pub = self.create_publisher(SourceScene, "source_scene", LATCHED)
        self.marker_pub = self.create_publisher(MarkerArray, "source_scene/markers", LATCHED)
        self.status_pub = self.create_publisher(DiagnosticArray, TOPIC, 10)
        if self.mode == "truth":
            self.create_subscription(GroundTruth, "sim/ground_truth", self.on_truth, LATCHED)
        elif self.mode == "rgbd":
            self.create_subscription(Image, "source_camera/color/image_raw", lambda m: self.on_frame("color", m), camera_qos)
            self.create_subscription(Image, "source_camera/depth/image_raw", lambda m: self.on_frame("depth", m), camera_qos)
            self.create_subscription(CameraInfo, "source_camera/camera_info", lambda m: self.on_frame("info", m), camera_qos)
            self.create_subscription(PoseStamped, "source_camera/pose", self.on_camera_pose, LATCHED)
        else:
            raise ValueError(f"parameter mode must be 'rgbd' or 'truth', got {self.mode!r}")
        self.create_subscription(MeasuredBoxes, "measured_boxes", self.on_measured, LATCHED)
        self.get_logger().info(f"source perception in {self.mode} mode")

    def on_camera_pose(self, msg: PoseStamped):
        self.world_T_camera = pose_to_matrix(msg.pose)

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
        result = perceive_source(frame)
        if result.refused:
            self.get_logger().error(f"frame {stamp} refused: {result.status}")
            self.status_pub.publish(frame_status(CAMERAS["source"], depth.header, result.status, used=False))
            return
        inside = over_area(result.boxes, self.area_min_xy, self.area_max_xy)
        self.get_logger().info(f"frame {stamp}: {result.status}, {len(result.boxes)} boxes, "
                               f"{len(result.boxes) - len(inside)} outside the source area")
        self.status_pub.publish(frame_status(CAMERAS["source"], depth.header, result.status, used=True,
                                             boxes=len(inside), outside_area=len(result.boxes) - len(inside)))
        self.last_frame = (depth.header, [(i, b.size, b.world_T_box, b.uncertain) for i, b in enumerate(inside)])
        self.publish_scene(*self.measured_frame())

    def on_measured(self, msg: MeasuredBoxes):
        self.measured = msg
        if self.mode == "rgbd" and self.last_frame is not None:
            self.publish_scene(*self.measured_frame())

    def measured_frame(self):
        """(header, boxes) of the last frame with the measured boxes in place of the detections of their tops."""
        header, boxes = self.last_frame
        if not boxes or not self.measured.boxes:
            return header, boxes
        _, measured_sizes, measured_poses = box_arrays(self.measured.boxes)
        sizes, poses, uncertain, source = with_measurements([b[1] for b in boxes], [b[2] for b in boxes],
                                                            [b[3] for b in boxes], measured_sizes, measured_poses)
        if np.any(source >= 0):
            self.get_logger().info(f"{int(np.sum(source >= 0))} of {len(boxes)} boxes as measured held")
        return header, [(b[0], s, T, tuple(u)) for b, s, T, u in zip(boxes, sizes, poses, uncertain)]

    def on_truth(self, msg: GroundTruth):
        ids, sizes, poses = box_arrays(msg.boxes)
        keep = np.asarray(msg.location, dtype=np.int64) == SOURCE
        boxes = [(int(i), s, T, (False, False, False)) for i, s, T in zip(ids[keep], sizes[keep], poses[keep])]
        self.publish_scene(msg.header, boxes)

    def publish_scene(self, header, boxes):
        """Publish the scene of ``(id, size (3,) m, world_T_box, uncertain (3,))`` with its precedence."""
        self.sequence += 1
        scene = SourceScene(header=header, sequence=self.sequence, measurements_revision=self.measured.revision)
        scene.header.frame_id = "world"
        scene.boxes = [detected_box(i, size, pose, uncertain) for i, size, pose, uncertain in boxes]
        if boxes:
            ids = [b[0] for b in boxes]
            prec = extract_oriented_precedence(np.array([b[1] for b in boxes]), np.array([b[2] for b in boxes]),
                                               self.support_z, self.precedence_config)
            scene.edges = edges_to_msgs(edges(prec, np.ones(prec.n, bool)), ids)
        self.scene_pub.publish(scene)
        self.marker_pub.publish(box_markers(scene.header, "source", [(b[0], b[1], b[2]) for b in boxes]))


def main(args=None):
    rclpy.init(args=args)
    node = SourcePerceptionNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
