"""Motion executor node: the ``execute_pick_place`` action (tapnet_interfaces/ExecutePickPlace).

``mode: plan`` plans the pick and place with ``MotionPlanner.plan_pick_place`` against the latest
``source_scene`` and the boxes the latched ``cell_state`` packed in the open container, from the arm's
``joint_states``, then runs it on the arm (``sim/execute_trajectory``) with the
vacuum (``sim/suction``, std_srvs/SetBool) switched between the parts. ``mode: teleport`` asks the simulator
to put the box at its planned resting pose (``sim/teleport_box``). Feedback names the phase; a cancel stops
between trajectory pieces. The ``check_grasps`` service (tapnet_interfaces/CheckGrasps) lists the faces of
a scene's boxes the arm cannot take where they lie (``MotionPlanner.pick_failure``; none in teleport mode).
"""
from __future__ import annotations

import threading

import numpy as np
import rclpy
from rclpy.action import ActionClient, ActionServer, CancelResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool
from tapnet_interfaces.action import ExecutePickPlace, ExecuteTrajectory
from tapnet_interfaces.msg import CellState, SourceScene
from tapnet_interfaces.srv import CheckGrasps, TeleportBox

from ..cell import CellLayout
from ..planner import MotionPlanner, PlanFailure, PlannerConfig, SceneBox
from . import convert

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
CALL_TIMEOUT_S = 60.0
Outcome = ExecutePickPlace.Result
TELEPORT_OUTCOMES = {TeleportBox.Response.INACTIVE: Outcome.ERROR, TeleportBox.Response.NO_BOX: Outcome.NO_BOX,
                     TeleportBox.Response.COVERED: Outcome.COVERED,
                     TeleportBox.Response.FACE_BLOCKED: Outcome.FACE_BLOCKED}
"""The goal's outcome when the simulator refuses a teleport, by its refusal."""


class Canceled(Exception):
    """The goal was canceled between two pieces of motion."""


class TurnTakingActionClient(ActionClient):
    """An ActionClient whose requests and the handling of their replies take turns.

    rclpy's ActionClient (Jazzy 7.1) files a goal, result or cancel request as pending only after sending
    it. Sent from one thread of the multi-threaded executor while another handles the replies, a quick
    reply can be handled first and is dropped ("Ignoring unexpected goal response"), and the wait for it
    never ends. Here sending and filing a request hold one lock, and handling replies holds it too.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._turn = threading.RLock()

    def send_goal_async(self, *args, **kwargs):
        with self._turn:
            return super().send_goal_async(*args, **kwargs)

    def _get_result_async(self, goal_handle):  # behind ClientGoalHandle.get_result_async
        with self._turn:
            return super()._get_result_async(goal_handle)

    def _cancel_goal_async(self, goal_handle):  # behind ClientGoalHandle.cancel_goal_async
        with self._turn:
            return super()._cancel_goal_async(goal_handle)

    async def execute(self, taken_data):
        with self._turn:
            await super().execute(taken_data)


class ExecutorNode(Node):

    def __init__(self):
        super().__init__("motion_executor")
        self.mode = self.declare_parameter("mode", "plan").value
        self.metres_per_unit = self.declare_parameter("metres_per_unit", 0.004).value
        self.sample_hz = self.declare_parameter("sample_hz", 250.0).value
        corner = tuple(self.declare_parameter("container_min_corner", [-0.2, 0.32, 0.76]).value)
        cup = self.declare_parameter("cup_length_m", 0.30).value
        self.planner = MotionPlanner(CellLayout(container_min_corner=corner), PlannerConfig.for_tool(cup, self.declare_parameter("cup_radius_m", 0.02).value))
        self.scene: SourceScene | None = None
        self.cell: CellState | None = None
        self.vacuum_held = False
        """The vacuum switch (``sim/vacuum_held``) says the cup holds a box: a goal canceled or failed while
        holding one leaves it so, the box in the cup wherever the arm stopped."""
        self.q: np.ndarray | None = None
        group = ReentrantCallbackGroup()
        self.create_subscription(SourceScene, "source_scene", self.on_scene, LATCHED, callback_group=group)
        self.create_subscription(JointState, "joint_states", self.on_joints, 10, callback_group=group)
        self.create_subscription(CellState, "cell_state", self.on_cell, LATCHED, callback_group=group)
        self.create_subscription(Bool, "sim/vacuum_held", self.on_vacuum, LATCHED, callback_group=group)
        self.arm = TurnTakingActionClient(self, ExecuteTrajectory, "sim/execute_trajectory", callback_group=group)
        self.suction = self.create_client(SetBool, "sim/suction", callback_group=group)
        self.teleport = self.create_client(TeleportBox, "sim/teleport_box", callback_group=group)
        self.server = ActionServer(self, ExecutePickPlace, "execute_pick_place", self.on_execute,
                                   cancel_callback=lambda _: CancelResponse.ACCEPT, callback_group=group)
        self.create_service(CheckGrasps, "check_grasps", self.on_check_grasps, callback_group=group)
        self.get_logger().info(f"motion executor in {self.mode} mode")

    def on_scene(self, msg: SourceScene):
        self.scene = msg

    def on_joints(self, msg: JointState):
        self.q = np.array(msg.position, float)

    def on_cell(self, msg: CellState):
        self.cell = msg

    def on_vacuum(self, msg: Bool):
        self.vacuum_held = msg.data

    def packed(self):
        """The boxes the cell packed in the open container, as the planner's obstacles."""
        cell = self.cell
        slots = [] if cell is None else [(p.pick_index, p.corner, p.extent) for p in cell.placements
                                         if p.container_index == cell.open_container]
        return self.planner.layout.packed_obstacles(slots, self.metres_per_unit)

    def on_check_grasps(self, request, response):
        scene, q = self.scene, self.q
        if scene is None or scene.sequence != request.scene_sequence or q is None:
            response.message = (f"scene {request.scene_sequence} asked, "
                                f"{'none' if scene is None else scene.sequence} held"
                                f"{'' if q is not None else ', no joint state yet'}")
            return response
        response.success = True
        if self.mode == "teleport":
            response.message = "teleport mode: the simulator takes any face"
            return response
        boxes = [SceneBox(b.id, convert.pose_to_matrix(b.pose), convert.vector(b.size)) for b in scene.boxes]
        for box in boxes:
            for axis in range(3):
                for side in (1, -1):
                    failure = self.planner.pick_failure(boxes, box.id, axis, side, q)
                    if failure is not None:
                        response.box_ids.append(box.id)
                        response.axes.append(axis)
                        response.sides.append(side)
                        response.reasons.append(failure.reason)
        response.message = f"{len(response.box_ids)} of {6 * len(boxes)} faces out of the arm's take"
        return response

    def on_execute(self, goal_handle):
        result = ExecutePickPlace.Result()
        try:
            run = self.teleported if self.mode == "teleport" else self.planned
            result.outcome, result.message, placed, result.failed_at_pick = run(goal_handle)
            result.success = result.outcome == Outcome.PLACED
            if placed is not None:
                result.placed_pose = convert.matrix_to_pose(placed)
        except Canceled as why:
            goal_handle.canceled()
            result.outcome, result.message = Outcome.ERROR, f"canceled: {why}"
            return result
        except Exception as error:  # report, never crash the cell
            result.success, result.outcome = False, Outcome.ERROR
            result.message = f"executor error: {type(error).__name__}: {error}"
        goal_handle.succeed() if result.success else goal_handle.abort()
        return result

    def teleported(self, goal_handle):
        """(outcome, message, placed world_T_box or None, failed at the pick) of the simulator's teleport."""
        plan = goal_handle.request.plan
        self.feedback(goal_handle, "transfer", 0.5)
        request = TeleportBox.Request(tip_pose=plan.pick_pose, pick_pose=plan.box_pose, size=plan.box_size,
                                      place_pose=plan.placed_box_pose)
        reply = self.wait(self.teleport.call_async(request), "sim/teleport_box")
        self.feedback(goal_handle, "retreat", 1.0)
        if not reply.success:
            return TELEPORT_OUTCOMES.get(reply.refusal, Outcome.ERROR), f"teleport: {reply.message}", None, True
        return Outcome.PLACED, "placed", convert.pose_to_matrix(reply.placed_pose), False

    def planned(self, goal_handle):
        """(outcome, message, placed world_T_box or None, failed at the pick) of the planned pick and place."""
        plan, scene, q = goal_handle.request.plan, self.scene, self.q
        if scene is None or q is None:
            return Outcome.NO_MOTION, "plan: no source scene or joint state received yet", None, False
        if self.vacuum_held:  # the next grasp would "hold" that box again and carry it to this plan's slot
            return (Outcome.ERROR, "the vacuum holds a box from a goal that did not finish, where the arm stopped: "
                    "take it off and vent the vacuum (sim/suction false) first", None, False)
        # The box to move as the plan has it (its side and state refer to that pose: a re-measured box's
        # measured pose, whose axes need not be the perceived ones), its neighbours as perceived.
        target = SceneBox(plan.box_id, convert.pose_to_matrix(plan.box_pose), convert.vector(plan.box_size))
        boxes = [target] + [SceneBox(b.id, convert.pose_to_matrix(b.pose), convert.vector(b.size))
                            for b in scene.boxes if b.id != plan.box_id]
        corner_m = np.asarray(plan.slot_corner, float) * self.metres_per_unit
        extent_m = np.asarray(plan.slot_extent, float) * self.metres_per_unit
        chain = self.planner.plan_pick_place(boxes, plan.box_id, plan.packing_state, plan.grasp_side, corner_m,
                                             extent_m, q, self.packed())
        if isinstance(chain, PlanFailure):
            return Outcome.NO_MOTION, f"plan: {chain.reason}", None, chain.at_pick
        names = [seg.name for seg in chain.segments]
        durations = [seg.duration_s for seg in chain.segments]
        sampled = chain.sample(self.sample_hz)
        collisions = []
        for what, mask in convert.vacuum_parts(names, durations, sampled.t_s):
            t = sampled.t_s[mask]
            reply = self.run_part(goal_handle, convert.joint_trajectory(t - t[0], sampled.q[mask]), names, durations,
                                  float(t[0]), float(sampled.t_s[-1]))
            collisions += [f"{c} ({what})" for c in reply.collisions]
            if not reply.success:
                return Outcome.EXECUTION_FAILED, f"execution ({what}): {reply.message}", None, False
            if what == "to grasp":
                self.feedback(goal_handle, "grasp", float(t[-1] / sampled.t_s[-1]))
                held = self.wait(self.suction.call_async(SetBool.Request(data=True)), "sim/suction")
                self.get_logger().info(f"box {plan.box_id}: vacuum on at the grasp: {held.message}")
                if not held.success:  # back the way it came: left at the grasp the arm stood in the pile, and
                    # above it, in the source camera's view, it was perceived as a box
                    times, q_back = convert.back_out(names, durations, sampled.t_s, sampled.q)
                    self.run_part(goal_handle, convert.joint_trajectory(times, q_back), names, durations,
                                  float(t[-1]), float(sampled.t_s[-1]), phase="retreat")
                    return (Outcome.EXECUTION_FAILED, f"execution: suction did not hold the box ({held.message})",
                            None, False)
            elif what == "holding":
                self.feedback(goal_handle, "release", float(t[-1] / sampled.t_s[-1]))
                self.wait(self.suction.call_async(SetBool.Request(data=False)), "sim/suction")
        message = "placed" + (f" with {len(collisions)} contacts: {'; '.join(collisions[:3])}" if collisions else "")
        return Outcome.PLACED, message, chain.world_T_box_placed, False

    def run_part(self, goal_handle, trajectory, names, durations, t0: float, total: float, phase: str = ""):
        """Execute one part on the arm, turning its progress into phase feedback (``phase``, else the chain's
        phase at that time); raises Canceled."""
        duration = trajectory.points[-1].time_from_start.sec + trajectory.points[-1].time_from_start.nanosec * 1e-9

        def on_feedback(msg):
            t = t0 + msg.feedback.progress * duration
            self.feedback(goal_handle, phase or convert.phase_at(names, durations, t), t / total)

        handle = self.wait(self.arm.send_goal_async(ExecuteTrajectory.Goal(trajectory=trajectory),
                                                    feedback_callback=on_feedback), "sim/execute_trajectory goal")
        if not handle.accepted:
            raise RuntimeError("the arm refused the trajectory")
        outcome = handle.get_result_async()
        while not outcome.done():
            if goal_handle.is_cancel_requested:
                self.wait(handle.cancel_goal_async(), "trajectory cancel")
                self.wait(outcome, "trajectory result")
                raise Canceled("arm stopped on request")
            threading.Event().wait(0.02)
        return outcome.result().result

    def feedback(self, goal_handle, phase: str, progress: float):
        goal_handle.publish_feedback(ExecutePickPlace.Feedback(phase=phase, progress=float(min(max(progress, 0.0), 1.0))))

    def wait(self, future, what: str):
        """The result of ``future``, waited for in this callback thread (the executor serves the others)."""
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        if not done.wait(CALL_TIMEOUT_S):
            raise TimeoutError(f"no answer from {what} within {CALL_TIMEOUT_S} s")
        return future.result()


def main(args=None):
    rclpy.init(args=args)
    node = ExecutorNode()
    try:
        rclpy.spin(node, executor=MultiThreadedExecutor(num_threads=4))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
