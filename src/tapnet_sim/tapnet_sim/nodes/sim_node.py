"""Simulator node (lifecycle): the pybullet cell behind the same interfaces a real camera and arm will have.

configure builds the cell; activate starts publishing. While active it publishes, on every capture, each
camera's ``<camera>_camera/color/image_raw`` (rgb8), ``<camera>_camera/depth/image_raw`` (32FC1, m) and
``<camera>_camera/camera_info`` with sensor-data QoS, the latched ``<camera>_camera/pose`` (world_T_camera,
OpenCV frame) and the evaluation-only latched ``sim/ground_truth``; ``joint_states`` at ``joint_state_hz``.
It serves the arm as the ``sim/execute_trajectory`` action and the vacuum as ``sim/suction``
(std_srvs/SetBool), whose switch it publishes latched on ``sim/vacuum_held`` (std_msgs/Bool: a box is held,
as a vacuum gripper's pressure switch tells), and the cell as ``sim/reset_scene``, ``sim/capture``, ``sim/teleport_box`` and
``sim/swap_container``, and ``sim/present_held_box`` (the measuring camera's view of a box as if lifted
by the suction tip, for re-measuring its hidden extent in teleport mode). With ``autostart`` it configures and activates itself.
``depth_dropouts`` lists frames (1 for the first published, counted from activation) whose source camera
depth comes out all NaN, a depth camera's dropped frame, for the fault test of the cell.

Every pybullet call runs on the main thread (``SimThread``), which made the client and its EGL context:
callbacks run in executor threads and hand their simulator work over. So EGL renders here too, and the
pybullet client is never touched by two threads at once. Frames carry colour and depth only (no
segmentation mask pass).
"""
from __future__ import annotations

import threading
import time
from dataclasses import replace

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.action import ActionServer, CancelResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Bool, Header
from std_srvs.srv import SetBool
from tapnet_interfaces.action import ExecuteTrajectory
from tapnet_interfaces.msg import GroundTruth
from tapnet_interfaces.srv import Capture, PresentHeldBox, ResetScene, SwapContainer, TeleportBox
from tapnet_perception.nodes.convert import LATCHED, array_to_image, image_qos, camera_info, detected_box, \
    matrix_to_pose, pose_to_matrix, vector
from tapnet_policy.generators import generate, source_layout

from ..cell import CAMERA_NAMES, Cell
from ..config import DepthNoiseConfig, SimConfig
from ..frames import pose_from_matrix
from ..robot import JOINT_NAMES
from . import teleport
from .sim_thread import SimThread

import pybullet as p  # noqa: E402  (after the cell, which connects it)

RESULT_KEEP_S = 10
"""How long a finished trajectory goal is kept for its result request (s). The executor asks at once; rclpy's
default, 900 s, kept every goal's trajectory (about 2 MB of messages a pick at 250 Hz), and the sim grew
about 18 MB an episode with the arm."""

FRAME_ACK_S = 5.0
"""Longest a capture waits for its frames to reach every reliable reader (``SimNode.wait_for_frames_acked``);
a reader that takes longer is too slow for the cell, and the capture goes on without it."""


class SimNode(LifecycleNode):

    def __init__(self):
        super().__init__("sim")
        self.declare_parameter("autostart", True)
        self.declare_parameter("depth_noise", False)
        self.declare_parameter("joint_state_hz", 10.0)
        self.declare_parameter("chunk_s", 0.25)
        self.declare_parameter("prefer_egl", True)
        self.declare_parameter("image_qos", "sensor")
        self.declare_parameter("depth_dropouts", [0])
        self.sim = SimThread()
        self.frames_published = 0
        self.cell: Cell | None = None
        self.rng = np.random.default_rng(0)
        self.episode, self.open_container = 0, 0
        self.shipped: dict[int, int] = {}
        self.pubs = {}

    # ---- lifecycle -------------------------------------------------------------------------------------
    def on_configure(self, state) -> TransitionCallbackReturn:
        noise = DepthNoiseConfig() if self.get_parameter("depth_noise").value else None
        self.cell = self.sim.call(Cell, SimConfig(depth_noise=noise), self.get_parameter("prefer_egl").value)
        camera_qos = image_qos(self.get_parameter("image_qos").value)
        for camera in CAMERA_NAMES:
            for kind, msg_type in (("color/image_raw", Image), ("depth/image_raw", Image), ("camera_info", CameraInfo)):
                self.pubs[f"{camera}/{kind}"] = self.create_lifecycle_publisher(msg_type, f"{camera}_camera/{kind}", camera_qos)
            self.pubs[f"{camera}/pose"] = self.create_lifecycle_publisher(PoseStamped, f"{camera}_camera/pose", LATCHED)
        self.pubs["truth"] = self.create_lifecycle_publisher(GroundTruth, "sim/ground_truth", LATCHED)
        self.pubs["joints"] = self.create_lifecycle_publisher(JointState, "joint_states", 10)
        self.pubs["vacuum"] = self.create_lifecycle_publisher(Bool, "sim/vacuum_held", LATCHED)
        group = ReentrantCallbackGroup()
        for srv_type, name, callback in ((ResetScene, "sim/reset_scene", self.on_reset_scene),
                                         (Capture, "sim/capture", self.on_capture),
                                         (TeleportBox, "sim/teleport_box", self.on_teleport_box),
                                         (PresentHeldBox, "sim/present_held_box", self.on_present_held_box),
                                         (SwapContainer, "sim/swap_container", self.on_swap_container),
                                         (SetBool, "sim/suction", self.on_suction)):
            self.create_service(srv_type, name, lambda request, response, cb=callback: self.sim.call(cb, request, response),
                                callback_group=group)
        self.action_server = ActionServer(self, ExecuteTrajectory, "sim/execute_trajectory", self.on_execute,
                                          cancel_callback=lambda _: CancelResponse.ACCEPT, callback_group=group,
                                          result_timeout=RESULT_KEEP_S)
        self.create_timer(1.0 / self.get_parameter("joint_state_hz").value, self.publish_joints,
                          callback_group=MutuallyExclusiveCallbackGroup())
        self.get_logger().info(f"cell configured, renderer {self.cell.renderer.name}")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        result = super().on_activate(state)
        self.sim.call(self.publish_frames)
        self.publish_vacuum()
        return result

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        if self.cell is not None:
            self.sim.call(self.cell.close)
            self.cell = None
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        return self.on_cleanup(state)

    @property
    def active(self) -> bool:
        return self.cell is not None and self.pubs["joints"].is_activated

    # ---- publishing ------------------------------------------------------------------------------------
    def publish_vacuum(self):
        self.pubs["vacuum"].publish(Bool(data=self.cell.suction.holding))

    def publish_joints(self):
        if not self.active:
            return
        q = self.sim.call(self.cell.robot.q)
        msg = JointState(name=list(JOINT_NAMES), position=[float(v) for v in q])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pubs["joints"].publish(msg)

    def publish_frames(self):
        """Render both cameras and publish them with the ground truth, all under one stamp; returns it."""
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id="world")
        self.frames_published += 1
        dropped = self.frames_published in self.get_parameter("depth_dropouts").value
        for camera in CAMERA_NAMES:
            frame = self.cell.cameras[camera].capture(self.cell.scene.box_bodies, self.rng, segmentation=False)
            if dropped and camera == "source":
                self.get_logger().warn(f"frame {self.frames_published}: source depth dropped (depth_dropouts)")
                frame = replace(frame, depth=np.full_like(frame.depth, np.nan))
            rig = self.cell.cameras[camera]
            optical = Header(stamp=header.stamp, frame_id=f"{camera}_camera_optical")
            self.pubs[f"{camera}/pose"].publish(PoseStamped(header=header, pose=matrix_to_pose(rig.world_T_camera)))
            self.pubs[f"{camera}/camera_info"].publish(camera_info(rig.K, rig.config.width, rig.config.height, optical))
            self.pubs[f"{camera}/color/image_raw"].publish(array_to_image(frame.color, optical))
            self.pubs[f"{camera}/depth/image_raw"].publish(array_to_image(frame.depth, optical))
        self.pubs["truth"].publish(self.ground_truth(header))
        self.wait_for_frames_acked()
        return header.stamp

    def wait_for_frames_acked(self):
        """Hold the capture until every reliable reader has the frames (at most ``FRAME_ACK_S``): a capture
        is answered, and the cell goes on, only once they are delivered, so the recorder's bag has each frame
        and the sim can stop after the last capture without taking frames still in flight with it."""
        deadline = time.monotonic() + FRAME_ACK_S
        for camera in CAMERA_NAMES:
            for kind in ("camera_info", "color/image_raw", "depth/image_raw"):
                left = max(deadline - time.monotonic(), 0.0)
                self.pubs[f"{camera}/{kind}"].wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))

    def ground_truth(self, header) -> GroundTruth:
        scene, config = self.cell.scene, self.cell.config
        lo = np.asarray(config.source.centre_xy_m) - np.asarray(config.source.size_xy_m) / 2
        hi = lo + np.asarray(config.source.size_xy_m)
        contents = set(scene.container_contents()[0])
        truth = GroundTruth(header=header, episode=self.episode, metres_per_unit=config.scale.metres_per_unit)
        for box in scene.boxes():
            truth.boxes.append(detected_box(box.box_id, box.size_m, box.world_T_box))
            truth.location.append(teleport.location_of(
                box.world_T_box[:3, 3], lo, hi, config.table.top_z_m, box.box_id in contents, self.open_container,
                self.shipped.get(box.box_id)))
        return truth

    # ---- services (on the sim thread) -------------------------------------------------------------------
    def on_reset_scene(self, request, response):
        if not self.active:
            response.success, response.message = False, "sim is not active"
            return response
        scene = self.cell.scene
        if self.cell.suction.holding:
            self.cell.suction.deactivate()
            self.publish_vacuum()
        scene.remove_boxes()
        self.cell.robot.reset(np.asarray(self.cell.config.robot.home_q_rad))
        self.rng = np.random.default_rng(request.seed)
        self.episode, self.open_container, self.shipped = request.episode, 0, {}
        try:
            sizes = np.asarray(generate(request.generator, request.box_count, self.rng), dtype=np.int64)
            settle = (scene.add_boxes_stacked(sizes, self.rng) if request.stacked
                      else scene.add_boxes_layout(sizes, source_layout(sizes)))
        except ValueError as error:
            response.success, response.message = False, str(error)
            return response
        response.stamp = self.publish_frames()
        response.success = True
        response.message = f"{len(sizes)} boxes, settled={settle.settled}"
        return response

    def on_capture(self, request, response):
        if self.active:
            response.stamp = self.publish_frames()
        return response

    def on_teleport_box(self, request, response):
        response.box_id = -1
        if not self.active:
            response.success, response.message, response.refusal = False, "sim is not active", response.INACTIVE
            return response
        scene = self.cell.scene
        truth = scene.boxes()
        world_T_perceived = pose_to_matrix(request.pick_pose)
        world_T_tip = pose_to_matrix(request.tip_pose)
        box_id, why = self.box_under_cup(world_T_tip)
        refusal, why = (response.NO_BOX, why) if box_id < 0 else self.blocked(box_id, world_T_tip)
        if refusal != response.TAKEN:
            response.success, response.message, response.refusal = False, why, refusal
            return response
        target = teleport.teleport_target(truth[box_id].world_T_box, world_T_perceived,
                                          pose_to_matrix(request.place_pose), truth[box_id].size_m,
                                          vector(request.size))
        body = scene.box_bodies[box_id]
        placed, met, depth = teleport.lowered(self.cell.client, body, target)
        if depth > teleport.PLACE_PUSH_M:
            offset_m = np.linalg.norm(truth[box_id].world_T_box[:3, 3] - world_T_perceived[:3, 3])
            self.get_logger().info(f"box {box_id} at its planned pose overlaps {self.cell.name_of_body(met)} by "
                                   f"{1e3 * depth:.1f} mm: put {1e3 * (placed[2, 3] - target[2, 3]):.1f} mm higher "
                                   f"(true size {np.round(truth[box_id].size_m, 3).tolist()} m, planned "
                                   f"{np.round(vector(request.size), 3).tolist()} m, true centre "
                                   f"{1e3 * offset_m:.0f} mm from the perceived one)")
        p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=self.cell.client)
        scene.settle()
        response.placed_pose = matrix_to_pose(scene.world_T_box(box_id))
        response.success, response.message, response.box_id = True, "teleported", box_id
        return response

    def box_under_cup(self, world_T_tip: np.ndarray) -> tuple[int, str]:
        """(id, "") of the source box the suction cup at ``world_T_tip`` takes, or (-1, why)."""
        scene = self.cell.scene
        body, offset = scene.first_contact(world_T_tip, teleport.CUP_LOOKOUT_M)
        box_id = scene.box_id_of_body(body)
        where = f"the suction cup at {np.round(world_T_tip[:3, 3], 3).tolist()}"
        if body < 0:
            return -1, f"{where} meets nothing within {teleport.CUP_LOOKOUT_M} m of the planned contact"
        what = f"box {box_id}" if box_id >= 0 else f"body {body} (not a box)"
        if abs(offset) > teleport.CUP_REACH_M:
            return -1, (f"{where} first meets {what} {abs(offset):.3f} m {'before' if offset < 0 else 'beyond'} "
                        f"the planned contact (reach {teleport.CUP_REACH_M} m)")
        if box_id < 0 or box_id in self.shipped or box_id in scene.container_contents()[0]:
            return -1, f"{where} meets {what}, which is not a box in the source"
        return box_id, ""

    def blocked(self, box_id: int, world_T_tip: np.ndarray) -> tuple[int, str]:
        """(TeleportBox refusal, why) of a gripper taking source box ``box_id`` with its cup at ``world_T_tip``
        (TAKEN, "" when it can): a box resting on it (COVERED), or one in the access volume of the face the
        cup takes (FACE_BLOCKED, ``teleport.ACCESS_DEPTH_M``)."""
        scene, refusal = self.cell.scene, TeleportBox.Response
        if others := scene.lying_on(box_id):
            return refusal.COVERED, f"box {box_id} cannot be taken: box {', '.join(map(str, others))} lies on it"
        if others := scene.in_the_way(box_id, -world_T_tip[:3, 2], teleport.ACCESS_DEPTH_M, teleport.ACCESS_TOLERANCE_M):
            return refusal.FACE_BLOCKED, (f"box {box_id} cannot be taken: box {', '.join(map(str, others))} in the "
                                          "gripper's way at that face")
        return refusal.TAKEN, ""

    def on_present_held_box(self, request, response):
        response.box_id = -1
        if not self.active:
            response.success, response.message = False, "sim is not active"
            return response
        world_T_tip = pose_to_matrix(request.tip_pose)
        box_id, why = self.box_under_cup(world_T_tip)
        if box_id >= 0:  # showing a box to the camera is a pick
            _, why = self.blocked(box_id, world_T_tip)
        if why:
            response.success, response.message = False, why
            return response
        frame, held_tip = self.cell.show_held_box(box_id, world_T_tip, self.rng)
        rig = self.cell.cameras["held_box"]
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id="held_box_camera_optical")
        response.held_tip_pose, response.camera_pose = matrix_to_pose(held_tip), matrix_to_pose(rig.world_T_camera)
        response.color, response.depth = array_to_image(frame.color, header), array_to_image(frame.depth, header)
        response.camera_info = camera_info(rig.K, rig.config.width, rig.config.height, header)
        response.success, response.message, response.box_id = True, "shown", box_id
        return response

    def on_swap_container(self, request, response):
        scene = self.cell.scene
        for box_id in scene.container_contents()[0]:
            if box_id in self.shipped:
                continue
            self.shipped[box_id] = self.open_container
            teleport.park(self.cell.client, scene.box_bodies[box_id], len(self.shipped))
        self.open_container = request.container_index
        scene.settle()
        response.success, response.message = True, f"container {request.container_index} in place"
        return response

    def on_suction(self, request, response):
        suction = self.cell.suction
        if request.data:
            held = suction.activate()
            response.success = held is not None
            response.message = f"holding box {held}" if held is not None else "no box at the cup"
        else:
            released = suction.deactivate()
            response.success, response.message = True, f"released box {released}"
        self.publish_vacuum()
        return response

    # ---- arm -------------------------------------------------------------------------------------------
    def on_execute(self, goal_handle):
        trajectory = goal_handle.request.trajectory
        times = np.array([pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9 for pt in trajectory.points])
        positions = np.array([pt.positions for pt in trajectory.points], float).reshape(-1, 6)
        result = ExecuteTrajectory.Result()
        if len(times) == 0 or list(trajectory.joint_names) not in ([], list(JOINT_NAMES)):
            goal_handle.abort()
            result.message = "empty trajectory or joint names other than the UR5e's"
            return result
        intended = goal_handle.request.intended_box
        pieces = teleport.chunks(times, positions, self.get_parameter("chunk_s").value)
        collisions: dict[str, None] = {}
        for k, piece in enumerate(pieces):
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
                result.message = f"canceled after {k} of {len(pieces)} pieces"
                result.collisions = list(collisions)
                return result
            report = self.sim.call(self.execute_piece, piece, intended)
            collisions.update({f"{c.what} with {c.other}": None for c in report.collisions})
            result.max_tracking_error_rad = max(result.max_tracking_error_rad, report.max_tracking_error_rad)
            goal_handle.publish_feedback(ExecuteTrajectory.Feedback(progress=(k + 1) / len(pieces)))
        goal_handle.succeed()
        result.success, result.collisions = True, list(collisions)
        result.message = "done" if not collisions else f"done with {len(collisions)} collisions"
        return result

    def execute_piece(self, piece, intended: int):
        """Run one trajectory piece on the arm (sim thread); its execution report."""
        robot, suction, scene = self.cell.robot, self.cell.suction, self.cell.scene
        intended_body = scene.box_bodies[intended] if 0 <= intended < len(scene.box_bodies) else None
        return robot.execute(piece, held_body=suction.held_body, intended_body=intended_body)


def main(args=None):
    rclpy.init(args=args)
    node = SimNode()
    if node.get_parameter("autostart").value:
        node.trigger_configure()
        node.trigger_activate()
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)

    def spin():
        try:
            executor.spin()
        except ExternalShutdownException:
            pass

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        node.sim.serve(lambda: rclpy.ok() and spinner.is_alive())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node.cell is not None:
            node.cell.close()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
