"""Policy node: the ``get_next_pick`` service (tapnet_interfaces/GetNextPick) over the latest source scene
and the cell's real placements.

Subscribes the latched ``source_scene`` and ``cell_state``; publishes ``chosen_pick/markers``. The policy is
``tapnet_policy.policies.make_policy(policy, seed, target, source)``. Each request restores a ``TapEnv`` from
the scene (sizes rounded to grid units, precedence from the scene's edges) and the cell state's placements,
so a restarted node continues where the cell is. Each box is planned ``placement_clearance_m`` larger than
perceived, the room the arm needs to lower it into its slot beside walls and neighbours (the motion
planner's grasp size margin; 0 where the simulator teleports boxes). The scene's boxes and precedence are
converted once, when the scene arrives, not on every request. ``inference_threads`` caps torch's intra-op
threads: one small network call a request is fastest on one thread, and on a loaded machine more threads
wait on each other (measured with ``tapnet-pick-bench``: p95 decision 750 ms with 2 threads, 10 ms with 1,
2 cores under load). An answer waits for its marker to be acknowledged by ``marker_readers`` readers at
least (``publish_acknowledged``).
"""
from __future__ import annotations

import time

from dataclasses import dataclass

import numpy as np
import rclpy
import torch
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from tapnet_interfaces.msg import EMS, CellState, PickPlan, SourceScene
from tapnet_interfaces.srv import GetNextPick
from tapnet_perception.nodes.convert import EVENTS, LATCHED, box_arrays, matrix_to_pose, pose_to_matrix, \
    precedence_from_msgs, set_vector, vector
from tapnet_perception.nodes.markers import box_markers
from tapnet_perception.precedence import Precedence
from visualization_msgs.msg import MarkerArray

from ..env import EnvConfig, TapEnv
from ..policies import CELL_POLICY, make_policy, packing_corners_of
from ..settings import Target
from .. import decision

Response = GetNextPick.Response
MARKER_ACK_S = 1.0
"""Longest an answer waits for its chosen-pick marker to reach every reader (the recorder): the marker is
the bag's record of the decision, and a reliable sample not yet acknowledged dies with its publisher."""
MARKER_MATCH_S = 10.0
"""Longest an answer waits for the marker publisher to match ``marker_readers`` readers. A reader not yet
matched is not waited for by the acknowledgement: a policy node killed after its second answer, still
unmatched with the recorder on a loaded machine, took two markers with it (a CI run of the fault test)."""


@dataclass(frozen=True)
class Scene:
    """A received ``SourceScene`` as arrays: box ids (n,), sizes (n, 3) m, world_T_box (n, 4, 4), which
    boxes have an estimated extent (n,), precedence."""

    msg: SourceScene
    ids: np.ndarray
    sizes_m: np.ndarray
    poses: np.ndarray
    uncertain: np.ndarray
    prec: Precedence | None
    """None when the scene's edges are invalid; ``error`` says why."""
    error: str = ""

    @classmethod
    def of(cls, msg: SourceScene) -> "Scene":
        ids, sizes_m, poses = box_arrays(msg.boxes)
        uncertain = np.array([any(b.uncertain) for b in msg.boxes], dtype=bool)
        try:
            return cls(msg, ids, sizes_m, poses, uncertain, precedence_from_msgs(msg.edges, ids))
        except ValueError as error:
            return cls(msg, ids, sizes_m, poses, uncertain, None, str(error))


def sure_sizes(uncertain: np.ndarray, held: int | None) -> np.ndarray:
    """(n,) bool: the boxes none of whose extents is an estimate; the held box is measured, so sure."""
    sure = ~uncertain
    if held is not None:
        sure[held] = True
    return sure


def excluded_grasps(request, ids: np.ndarray) -> np.ndarray | None:
    """``(n, 3, 2)`` bool, ``[box, local axis, side]`` (side 0 the face at -axis, 1 at +axis): the faces of
    the request's excluded boxes (every face) and grasps (box id, local axis, and the side when given, else
    both) over the scene's ``ids``; ids not in the scene are ignored. None when the grasp lists do not pair
    up or name an axis or side that does not exist."""
    boxes, axes, sides = (list(request.exclude_grasp_box_ids), list(request.exclude_grasp_axes),
                          list(request.exclude_grasp_sides))
    if len(boxes) != len(axes) or any(axis > 2 for axis in axes) or (sides and len(sides) != len(boxes)) \
            or any(side not in (-1, 0, 1) for side in sides):
        return None
    excluded = np.zeros((len(ids), 3, 2), bool)
    excluded[np.isin(ids, np.asarray(request.exclude_box_ids, dtype=np.int64))] = True
    row = {int(box_id): k for k, box_id in enumerate(ids)}
    for box_id, axis, side in zip(boxes, axes, sides or [0] * len(boxes)):
        if box_id in row:
            excluded[row[box_id], axis, [0, 1] if side == 0 else [(side + 1) // 2]] = True
    return excluded


class PolicyNode(Node):

    def __init__(self):
        super().__init__("policy")
        spec = self.declare_parameter("policy", CELL_POLICY).value
        seed = self.declare_parameter("seed", 0).value
        target = Target(self.declare_parameter("target", "multi-last").value)
        source = self.declare_parameter("source_kind", "rand").value
        self.metres_per_unit = self.declare_parameter("metres_per_unit", 0.004).value
        self.clearance_m = self.declare_parameter("placement_clearance_m", 0.0).value
        self.marker_readers = self.declare_parameter("marker_readers", 0).value
        size = tuple(int(v) for v in self.declare_parameter("container_size_units", [100, 100, 100]).value)
        self.world_T_container = np.eye(4)
        self.world_T_container[:3, 3] = self.declare_parameter("container_min_corner", [-0.2, 0.32, 0.76]).value
        self.source_area = decision.SourceArea(
            tuple(self.declare_parameter("source_min_xy", [-0.35, -0.74]).value),
            tuple(self.declare_parameter("source_max_xy", [0.35, -0.18]).value),
            self.declare_parameter("source_wall_top_z", 1.0).value)
        torch.set_num_threads(self.declare_parameter("inference_threads", 1).value)
        self.policy = make_policy(spec, seed, target, source)
        self.env = TapEnv(EnvConfig(container_size=size, target=target,
                                    packing_corners=packing_corners_of(self.policy)))
        self.scene: Scene | None = None
        self.cell: CellState | None = None
        self.create_subscription(SourceScene, "source_scene", self.on_scene, LATCHED)
        self.create_subscription(CellState, "cell_state", self.on_cell_state, LATCHED)
        self.marker_pub = self.create_publisher(MarkerArray, "chosen_pick/markers", EVENTS)
        self.create_service(GetNextPick, "get_next_pick", self.on_get_next_pick)
        self.get_logger().info(f"policy {self.policy.name} ({target.value}) ready")

    def on_scene(self, msg: SourceScene):
        self.scene = Scene.of(msg)

    def on_cell_state(self, msg: CellState):
        self.cell = msg

    def on_get_next_pick(self, request, response):
        start = time.perf_counter()
        try:
            response.status, response.message = self.answer(request, response.plan)
        except Exception as error:  # a policy fault must not take the cell down: report it
            response.status, response.message = Response.POLICY_ERROR, f"{type(error).__name__}: {error}"
        response.decision_ms = (time.perf_counter() - start) * 1e3
        return response

    def answer(self, request, plan: PickPlan) -> tuple[int, str]:
        """Fill ``plan``; returns ``(status, message)``."""
        scene, cell = self.scene, self.cell
        if scene is None:
            return Response.STALE_SCENE, "no source scene received yet"
        if request.scene_sequence != scene.msg.sequence:
            return Response.STALE_SCENE, f"scene sequence {request.scene_sequence} is not the latest {scene.msg.sequence}"
        if cell is None:
            return Response.POLICY_ERROR, "no cell state received yet: cannot know what is packed"
        ids, sizes_m, poses, prec = scene.ids, scene.sizes_m, scene.poses, scene.prec
        if not len(ids):
            return Response.NO_FEASIBLE_PLACEMENT, "the source scene holds no box"
        held = None
        if request.only_box_id >= 0:
            measured = vector(request.measured_size)
            if request.only_box_id not in ids:
                return Response.INVALID_REQUEST, f"only_box_id {request.only_box_id} is not in scene {scene.msg.sequence}"
            if not np.all(np.isfinite(measured)) or measured.min() <= 0.0:
                return Response.INVALID_REQUEST, f"only_box_id needs a positive measured_size, got {measured.tolist()}"
            q, position = request.measured_pose.orientation, request.measured_pose.position
            pose_numbers = np.array([q.x, q.y, q.z, q.w, position.x, position.y, position.z])
            if not np.all(np.isfinite(pose_numbers)) or abs(np.linalg.norm(pose_numbers[:4]) - 1.0) > 1e-3:
                return Response.INVALID_REQUEST, "only_box_id needs a finite measured_pose with a unit quaternion"
            measured_pose = pose_to_matrix(request.measured_pose)
            held = int(np.flatnonzero(ids == request.only_box_id)[0])
            sizes_m, poses = sizes_m.copy(), poses.copy()
            sizes_m[held], poses[held] = measured, measured_pose
        elif request.only_box_id != -1:
            return Response.INVALID_REQUEST, f"only_box_id {request.only_box_id} is neither -1 nor a box id"
        if not np.all(np.isfinite(sizes_m)) or sizes_m.min() <= 0.0:
            return Response.INVALID_REQUEST, "the scene holds a box with a non-positive or non-finite size"
        if prec is None:
            return Response.INVALID_REQUEST, scene.error
        any_grasp = held is not None and request.any_grasp
        if any_grasp:  # put back where it was: its neighbours still block what they blocked
            prec = decision.in_measured_frame(prec, held, scene.poses[held], poses[held])
        elif held is not None:
            prec = decision.released(prec, held)
        excluded = excluded_grasps(request, ids)
        if excluded is None:
            return (Response.INVALID_REQUEST, f"exclude_grasp_box_ids ({len(request.exclude_grasp_box_ids)}), "
                    f"exclude_grasp_axes ({len(request.exclude_grasp_axes)}) and exclude_grasp_sides "
                    f"({len(request.exclude_grasp_sides)}, or none) must pair up, axes 0-2, sides -1, 0, 1")
        if held is not None:  # exclusions name the perceived frame's axes and sides; the held box is planned in its
            # measured frame, whose sides need not match the perceived ones: only a whole axis left out carries over
            excluded[held] = excluded[held].all(axis=-1)[decision.matching_axes(poses[held], scene.poses[held])][:, None]
        faces = decision.graspable_faces(prec, poses, sizes_m, self.source_area) & ~excluded
        excluded_axes = excluded.all(axis=-1)
        records = [(p.container_index, p.pick_index, p.packing_state, p.corner, p.extent) for p in cell.placements]
        try:
            decision.restore(self.env, decision.sizes_in_units(sizes_m, self.metres_per_unit, self.clearance_m), prec,
                             decision.placements_by_container(records, cell.open_container),
                             decision.state_filter(faces, excluded_axes, held, any_grasp),
                             sure=sure_sizes(scene.uncertain, held))
        except ValueError as error:
            return Response.INVALID_REQUEST, f"scene cannot be packed: {error}"
        chosen = decision.decide(self.env, self.policy, faces, poses)
        if chosen is None:
            return (Response.NO_FEASIBLE_PLACEMENT,
                    f"no box of {len(ids)} ({int(excluded_axes.all(axis=1).sum())} excluded, "
                    f"{len(self.env.unpackable)} perceived "
                    f"larger than the container) fits container {cell.open_container}")
        self.fill_plan(plan, chosen, int(ids[chosen.index]), sizes_m[chosen.index], poses[chosen.index])
        self.publish_acknowledged(box_markers(scene.msg.header, "chosen_pick", [
            (plan.box_id, sizes_m[chosen.index], poses[chosen.index])], 1.0))
        return Response.OK, ""

    def publish_acknowledged(self, markers: MarkerArray) -> None:
        """Publish the chosen pick's markers once ``marker_readers`` readers are matched, and return once
        they have them: the answer goes out after, so a node killed after answering loses no marker."""
        deadline = time.monotonic() + MARKER_MATCH_S
        while self.marker_pub.get_subscription_count() < self.marker_readers and time.monotonic() < deadline:
            time.sleep(0.01)
        self.marker_pub.publish(markers)
        self.marker_pub.wait_for_all_acked(Duration(seconds=MARKER_ACK_S))

    def fill_plan(self, plan: PickPlan, chosen: decision.Decision, box_id: int, size_m, world_T_box):
        axis = chosen.state // 2
        placed = decision.placed_box_pose(chosen.state, chosen.side, chosen.corner, chosen.extent,
                                          self.world_T_container, self.metres_per_unit)
        place_tool = decision.face_tool_pose(placed, size_m, axis, 1 if placed[2, axis] > 0 else -1)
        plan.box_id, plan.packing_state, plan.grasp_axis, plan.grasp_side = box_id, chosen.state, axis, chosen.side
        plan.pick_pose = matrix_to_pose(decision.face_tool_pose(world_T_box, size_m, axis, chosen.side))
        plan.place_pose = matrix_to_pose(place_tool)
        plan.container_index = chosen.container
        cx, cy, cz, dx, dy, dz = chosen.ems
        plan.ems = EMS(x=cx, y=cy, z=cz, length=dx, width=dy, height=dz, container_index=chosen.container)
        plan.score = chosen.score
        plan.slot_corner, plan.slot_extent = list(chosen.corner), list(chosen.extent)
        set_vector(plan.box_size, size_m)
        plan.box_pose = matrix_to_pose(world_T_box)
        plan.placed_box_pose = matrix_to_pose(placed)


def main(args=None):
    rclpy.init(args=args)
    node = PolicyNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
