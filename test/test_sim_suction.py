"""Suction pick, carry along a joint trajectory and release where commanded.

The joint trajectory comes from a damped-least-squares IK on the same airo-models URDF in Pinocchio (as in
Pinocchio's inverse-kinematics example); it is a test utility, not the cell's motion planner.
"""
import airo_models
import numpy as np
import pinocchio as pin
import pybullet as p
import pytest

from tapnet_sim.cell import Cell
from tapnet_sim.frames import pose_from_matrix
from tapnet_sim.robot import JointTrajectory

TOOL_DOWN = np.diag([1.0, -1.0, -1.0])
"""world_R_tip for a cup pointing straight down."""
MAX_JOINT_SPEED = 1.0
"""Peak joint speed of the test trajectories (rad/s)."""
READY_Q = np.array([-np.pi / 2, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
"""Arm over the source area, elbow up: where the test's pick starts (the swing to the container then stays
inside the pan joint's range)."""
SAMPLES_PER_SEGMENT = 20
"""Waypoints a smoothstep segment is sampled at."""


class DlsIk:
    """Cup-tip IK for the UR5e: q such that world_T_tip(q) = oMdes, by damped least squares."""

    DAMP = 1e-6
    DT = 0.5

    def __init__(self, world_T_base: np.ndarray, cup_length_m: float):
        self.model = pin.buildModelFromUrdf(airo_models.get_urdf_path("ur5e"))
        self.data = self.model.createData()
        tool0 = self.model.frames[self.model.getFrameId("tool0")]
        tip = pin.SE3(np.eye(3), np.array([0.0, 0.0, cup_length_m]))
        self.tip_id = self.model.addFrame(
            pin.Frame("tip", tool0.parentJoint, tool0.placement * tip, pin.FrameType.OP_FRAME))
        self.data = self.model.createData()
        self.base_M_world = pin.SE3(world_T_base).inverse()

    def world_T_tip(self, q: np.ndarray) -> np.ndarray:
        pin.forwardKinematics(self.model, self.data, q)
        return (self.base_M_world.inverse() * pin.updateFramePlacement(self.model, self.data, self.tip_id)).homogeneous

    def solve(self, world_T_tip: np.ndarray, q_seed: np.ndarray) -> np.ndarray:
        oMdes = self.base_M_world * pin.SE3(world_T_tip)
        q = q_seed.copy()
        for _ in range(500):
            pin.forwardKinematics(self.model, self.data, q)
            iMd = pin.updateFramePlacement(self.model, self.data, self.tip_id).actInv(oMdes)
            err = pin.log(iMd).vector
            if np.linalg.norm(err) < 1e-9:
                return q
            J = -pin.Jlog6(iMd.inverse()) @ pin.computeFrameJacobian(self.model, self.data, q, self.tip_id)
            v = -J.T @ np.linalg.solve(J @ J.T + self.DAMP * np.eye(6), err)
            q = pin.integrate(self.model, q, v * self.DT)
        raise AssertionError(f"IK did not converge to {world_T_tip[:3, 3]}")


def tip_pose(position) -> np.ndarray:
    world_T_tip = np.eye(4)
    world_T_tip[:3, :3] = TOOL_DOWN
    world_T_tip[:3, 3] = position
    return world_T_tip


def facing(ik: DlsIk, q: np.ndarray, tip_position) -> np.ndarray:
    """IK seed: q with the shoulder pan turned so that the tip swings round to the target's bearing: keeps
    the solver on the elbow-up branch it starts on even for far targets."""
    tip_xy = ik.world_T_tip(q)[:2, 3]
    seed = q.copy()
    seed[0] += np.arctan2(tip_position[1], tip_position[0]) - np.arctan2(tip_xy[1], tip_xy[0])
    return seed


def trajectory_through(ik: DlsIk, q_start: np.ndarray, tip_positions) -> JointTrajectory:
    """Joint waypoints through the cup-tip positions (cup down), each segment a smoothstep in time that peaks
    at MAX_JOINT_SPEED, stopping at every waypoint, then a short hold at the end."""
    waypoints = [q_start]
    for position in tip_positions:
        q = ik.solve(tip_pose(position), facing(ik, waypoints[-1], position))
        waypoints.append(waypoints[-1] + (q - waypoints[-1] + np.pi) % (2 * np.pi) - np.pi)
    times, positions = [0.0], [q_start]
    s = np.linspace(0, 1, SAMPLES_PER_SEGMENT + 1)[1:]
    for a, b in zip(waypoints, waypoints[1:]):
        duration = max(1.5 * np.abs(b - a).max() / MAX_JOINT_SPEED, 0.05)
        times.extend(times[-1] + s * duration)
        positions.extend(a + (b - a) * (3 * s[:, None] ** 2 - 2 * s[:, None] ** 3))
    times.append(times[-1] + 0.3)
    positions.append(positions[-1])
    return JointTrajectory(np.array(times), np.array(positions))


def straight(start, end, n: int = 6):
    """n points on the segment from start to end (excluded) to end (included), (3,) m each."""
    return [np.asarray(start) + (np.asarray(end) - np.asarray(start)) * s for s in np.linspace(0, 1, n)[1:]]


def swing(start, end, n: int = 8):
    """n points on the arc around the robot base axis from start to end (same height), in front of the robot."""
    angles = np.linspace(np.arctan2(start[1], start[0]), np.arctan2(end[1], end[0]), n + 1)[1:]
    radii = np.linspace(np.hypot(*start[:2]), np.hypot(*end[:2]), n + 1)[1:]
    return [np.array([r * np.cos(a), r * np.sin(a), end[2]]) for a, r in zip(angles, radii)]


@pytest.fixture(scope="module")
def pick_and_place():
    """Pick a box off the source area, carry it into the container, release it 1 mm above the floor."""
    with Cell(prefer_egl=False) as cell:
        size = np.array([50, 40, 30])
        cell.scene.add_boxes_layout(size[None], np.array([[25, 30, 0]]))
        world_T_box = cell.scene.world_T_box(0)
        ik = DlsIk(cell.scene.world_T_robot_base, cell.config.robot.cup_length_m)
        cell.robot.reset(READY_Q)
        top = world_T_box[:3, 3] + [0, 0, 0.06]
        above_pick = top + [0, 0, 0.5]
        approach = cell.robot.execute(
            trajectory_through(ik, cell.robot.q(), [above_pick, *straight(above_pick, top + [0, 0, 0.001])]),
            intended_body=cell.scene.box_bodies[0])
        held = cell.suction.activate()
        held_pose = cell.suction.tip_T_box.copy()
        container = cell.scene.containers[0]
        world_T_target = container.world_T_grid.copy()
        world_T_target[:3, 3] += [0.2, 0.2, 0.06 + 0.001]
        world_T_release = world_T_target @ np.linalg.inv(held_pose)
        above_place = world_T_release[:3, 3] + [0, 0, 0.5]
        carry = cell.robot.execute(
            trajectory_through(ik, cell.robot.q(), [
                *straight(top, above_pick), *swing(above_pick, above_place),
                *straight(above_place, world_T_release[:3, 3])]),
            held_body=cell.suction.held_body)
        released = cell.suction.deactivate()
        cell.scene.settle()
        yield dict(cell=cell, approach=approach, carry=carry, held=held, released=released,
                   world_T_target=world_T_target, world_T_box=cell.scene.world_T_box(0),
                   contents=cell.scene.container_contents())


def test_suction__holds_the_box_it_touches(pick_and_place):
    assert pick_and_place["held"] == 0
    assert pick_and_place["released"] == 0


def test_suction__releases_where_commanded_within_2mm(pick_and_place):
    error = pick_and_place["world_T_box"][:3, 3] - pick_and_place["world_T_target"][:3, 3]
    assert np.abs(error[:2]).max() < 0.002
    assert abs(error[2]) < 0.002
    assert pick_and_place["contents"] == [[0]]


def test_robot__trajectory_without_obstacles_reports_no_collision(pick_and_place):
    assert pick_and_place["approach"].collisions == ()
    assert pick_and_place["carry"].collisions == ()


def test_suction__holds_the_box_at_the_cup_face_not_one_against_the_tool_side():
    """The cup link is the whole tool: a box touching its side is not sucked on, the one under its face is."""
    with Cell(prefer_egl=False) as cell:
        cell.scene.add_boxes_layout(np.array([[50, 40, 30], [50, 40, 30]]), np.array([[0, 0, 0], [60, 0, 0]]))
        cell.robot.reset(READY_Q)
        world_T_tip = cell.robot.world_T_tip()
        half = cell.scene.boxes()[0].size_m / 2
        beside = world_T_tip.copy()  # box axes along the tip's: its -x face flush with the tool's side
        beside[:3, 3] = world_T_tip[:3, :3] @ [cell.config.robot.cup_radius_m + half[0] - 0.001, 0.0, -0.10] \
            + world_T_tip[:3, 3]
        below = world_T_tip.copy()  # its -z face 1 mm from the cup's face
        below[:3, 3] = world_T_tip[:3, :3] @ [0.0, 0.0, half[2] + 0.001] + world_T_tip[:3, 3]
        client = cell.client
        p.resetBasePositionAndOrientation(cell.scene.box_bodies[0], *pose_from_matrix(beside), physicsClientId=client)
        assert cell.suction.activate() is None
        p.resetBasePositionAndOrientation(cell.scene.box_bodies[1], *pose_from_matrix(below), physicsClientId=client)
        assert cell.suction.activate() == 1
