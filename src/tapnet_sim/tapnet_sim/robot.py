"""The UR5e of airo-models with a suction cup at tool0, position-controlled along joint trajectories.

The cup is a link of the robot (a fixed joint from tool0), added to the airo-models URDF in a temporary copy
whose mesh paths are made absolute. The cup link's frame is the cup tip, the tool centre point: tool0 moved
`RobotConfig.cup_length_m` along its z axis. Control runs at `PhysicsConfig.control_hz` (500 Hz, the UR
e-series servo rate): each tick sets the joint motors to the trajectory's linearly interpolated position and
velocity, then steps physics `physics_hz // control_hz` times (2 at the defaults), so physics runs at 1 kHz.
Contacts are checked every control tick.
"""
import os
import re
import tempfile
from dataclasses import dataclass
from typing import Callable, Optional

import airo_models
import numpy as np
import pybullet as p

from tapnet_sim.config import SimConfig
from tapnet_sim.frames import matrix_from_pose, pose_from_matrix

JOINT_NAMES = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
               "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
"""The six arm joints in controller order."""
CUP_LINK = "suction_cup"
"""Name of the added cup link; its frame is the cup tip."""
ARM_RGBA = (0.72, 0.74, 0.78, 1.0)
"""Colour of the arm links (the collision meshes' own materials are arbitrary)."""
CUP_RGBA = (0.1, 0.1, 0.1, 1.0)
"""Colour of the suction cup."""
BASE_LINKS = ("base_link", "base_link_inertia", "base")
"""Links that rest on the pedestal: their contact with it is no collision."""
FRAME_INERTIAL = ('<inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.001"/>'
                  '<inertia ixx="1e-9" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/></inertial>')
"""Mass and inertia of a link that is only a frame (1 g, 1e-9 kg m^2): next to nothing, and not pybullet's
default of 1 kg and 1 kg m^2 for a link without an inertial."""


@dataclass(frozen=True)
class JointTrajectory:
    """Joint positions at times, executed with linear interpolation between the waypoints."""

    times_s: np.ndarray
    """(k,) strictly increasing times from the start (s); the first is usually 0."""
    positions_rad: np.ndarray
    """(k, 6) joint positions (rad) in JOINT_NAMES order."""


@dataclass(frozen=True)
class Collision:
    """A pair of things that touched during a trajectory, other than intended contacts."""

    what: str
    """The moving part: a robot link name, or 'held box <id>'."""
    other: str
    """What it touched: 'table', 'pedestal', 'floor', 'container <i>', 'box <id>' or a robot link name."""
    first_time_s: float
    """Trajectory time of the first contact (s)."""
    max_penetration_m: float
    """Deepest penetration seen over the trajectory (m, >= 0)."""


@dataclass(frozen=True)
class ExecutionReport:
    """What a trajectory execution did."""

    collisions: tuple[Collision, ...]
    """Unintended contacts, each pair once."""
    final_q_rad: np.ndarray
    """(6,) measured joint positions at the end (rad)."""
    max_tracking_error_rad: float
    """Largest |commanded - measured| joint position over all ticks (rad)."""


class Robot:
    """UR5e plus suction cup in `client`, base at `world_T_base`; `name_of_body` names other bodies."""

    def __init__(self, client: int, config: SimConfig, world_T_base: np.ndarray,
                 name_of_body: Callable[[int], str]):
        self.client = client
        self.config = config
        self.name_of_body = name_of_body
        position, orientation = pose_from_matrix(world_T_base)
        self.body = p.loadURDF(_robot_urdf(config), position, orientation, useFixedBase=True,
                               flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        self.link_names = {-1: p.getBodyInfo(self.body, physicsClientId=client)[0].decode()}
        joints = {}
        for j in range(p.getNumJoints(self.body, physicsClientId=client)):
            info = p.getJointInfo(self.body, j, physicsClientId=client)
            joints[info[1].decode()] = info
            self.link_names[j] = info[12].decode()
        self.joints = [joints[name][0] for name in JOINT_NAMES]
        self.lower_rad = np.array([joints[name][8] for name in JOINT_NAMES])
        self.upper_rad = np.array([joints[name][9] for name in JOINT_NAMES])
        self.effort_nm = np.array([joints[name][10] for name in JOINT_NAMES])
        self.velocity_radps = np.array([joints[name][11] for name in JOINT_NAMES])
        self.cup_link = next(j for j, name in self.link_names.items() if name == CUP_LINK)
        for link in self.link_names:
            p.changeVisualShape(self.body, link, rgbaColor=CUP_RGBA if link == self.cup_link else ARM_RGBA,
                                physicsClientId=client)
        self.reset(np.asarray(config.robot.home_q_rad))

    def reset(self, q_rad: np.ndarray) -> None:
        """Teleport the arm to (6,) joint positions (rad) at rest and hold them there."""
        for joint, q in zip(self.joints, q_rad):
            p.resetJointState(self.body, joint, q, 0.0, physicsClientId=self.client)
        self._command(q_rad, np.zeros(6))

    def braked(self) -> Callable[[], None]:
        """What holds the idle arm where it stands now while boxes settle, called after each physics step:
        it puts the joints back there, at rest. The position controller's gains suit the control step
        (`PhysicsConfig.physics_hz`); at the settle step a stretched arm sagged 0.34 rad at the shoulder
        within 0.8 s, into the container it had just filled. A real arm idles with its brakes on."""
        q = self.q()

        def hold() -> None:
            for joint, q_j in zip(self.joints, q):
                p.resetJointState(self.body, joint, q_j, 0.0, physicsClientId=self.client)
        return hold

    def q(self) -> np.ndarray:
        """(6,) measured joint positions (rad)."""
        return np.array([s[0] for s in p.getJointStates(self.body, self.joints, physicsClientId=self.client)])

    def world_T_tip(self) -> np.ndarray:
        """(4, 4) pose of the cup tip (the TCP) in world."""
        state = p.getLinkState(self.body, self.cup_link, computeForwardKinematics=True, physicsClientId=self.client)
        return matrix_from_pose(state[4], state[5])

    def execute(self, trajectory: JointTrajectory, held_body: Optional[int] = None,
                intended_body: Optional[int] = None) -> ExecutionReport:
        """Track `trajectory` at the control rate and report unintended contacts.

        `held_body` is the box the suction holds (its contacts with anything but the cup are collisions);
        `intended_body` is the box the cup is meant to touch (a pick's target). Bodies are pybullet ids.
        """
        physics = self.config.physics
        substeps = physics.physics_hz // physics.control_hz
        times = np.asarray(trajectory.times_s, float)
        positions = np.asarray(trajectory.positions_rad, float)
        ticks = np.arange(0.0, times[-1] + 1e-9, 1.0 / physics.control_hz)
        q_cmd = np.column_stack([np.interp(ticks, times, positions[:, j]) for j in range(6)])
        qd_cmd = np.zeros_like(q_cmd)
        if len(times) > 1:
            segment = np.minimum(np.searchsorted(times, ticks, side="right") - 1, len(times) - 2)
            slopes = np.diff(positions, axis=0) / np.diff(times)[:, None]
            qd_cmd = np.where((ticks < times[-1])[:, None], slopes[segment], 0.0)
        collisions: dict[tuple[str, str], Collision] = {}
        max_error = 0.0
        for t, q_t, qd_t in zip(ticks, q_cmd, qd_cmd):
            self._command(q_t, qd_t)
            for _ in range(substeps):
                p.stepSimulation(physicsClientId=self.client)
            max_error = max(max_error, float(np.abs(q_t - self.q()).max()))
            self._record_contacts(t, held_body, intended_body, collisions)
        return ExecutionReport(tuple(collisions.values()), self.q(), max_error)

    def _command(self, q_rad: np.ndarray, qd_radps: np.ndarray) -> None:
        gain = self.config.robot.position_gain
        p.setJointMotorControlArray(
            self.body, self.joints, p.POSITION_CONTROL, targetPositions=q_rad, targetVelocities=qd_radps,
            forces=self.effort_nm, positionGains=[gain] * 6, velocityGains=[1.0] * 6, physicsClientId=self.client)

    def _record_contacts(self, t: float, held_body: Optional[int], intended_body: Optional[int],
                         collisions: dict) -> None:
        """Add this tick's unintended contacts of the arm and of the held box to `collisions`, keyed by pair.

        Intended: the cup touching the held or the intended box, the base links resting on the pedestal.
        Contacts between the held box and the arm are reported once, from the held box's side.
        """
        client = self.client
        touching = [(self.link_names[c[3]], c) for c in p.getContactPoints(bodyA=self.body, physicsClientId=client)
                    if c[2] != held_body and not (c[3] == self.cup_link and c[2] == intended_body)
                    and not (self.link_names[c[3]] in BASE_LINKS and self.name_of_body(c[2]) == "pedestal")]
        if held_body is not None:
            touching += [(f"held {self.name_of_body(held_body)}", c)
                         for c in p.getContactPoints(bodyA=held_body, physicsClientId=client)
                         if not (c[2] == self.body and c[4] == self.cup_link)]
        for what, contact in touching:
            other, other_link, distance = contact[2], contact[4], contact[8]
            if distance > 0.0:
                continue
            other_name = self.link_names[other_link] if other == self.body else self.name_of_body(other)
            previous = collisions.get((what, other_name))
            collisions[(what, other_name)] = Collision(
                what, other_name, previous.first_time_s if previous else float(t),
                max(-distance, previous.max_penetration_m if previous else 0.0))


def _robot_urdf(config: SimConfig) -> str:
    """Path of the airo-models UR5e URDF with absolute mesh paths and the suction cup link at tool0.

    Visuals use the collision meshes (about 10k triangles instead of 130k; the cable-label base becomes the
    plain base): same frames, and a 640x480 frame with the arm in view renders about three times faster.
    The frame links without mass (``base``, ``flange``, ``tool0``) get a negligible one (``FRAME_INERTIAL``):
    without it pybullet gives each 1 kg and 1 kg m^2, and the wrist's 28 N m could not swing the flange's
    two at the planned accelerations (wrist 2 lagged 1.85 degrees at a grasp, the cup met the face 11 mm
    off its centre and the box was placed 17 mm off).
    """
    robot = config.robot
    source = airo_models.get_urdf_path("ur5e")
    path = os.path.join(tempfile.gettempdir(),
                        f"tapnet_sim_ur5e_cup_{os.getpid()}_{robot.cup_length_m}_{robot.cup_radius_m}.urdf")
    if os.path.exists(path):
        return path
    with open(source) as f:
        text = f.read()
    folder = os.path.dirname(source)
    for name in set(re.findall(r'filename="visual/(\w+)\.obj"', text)):
        lean = name if os.path.exists(f"{folder}/collision/{name}.obj") else "base"
        text = text.replace(f'filename="visual/{name}.obj"', f'filename="collision/{lean}.obj"')
    text = text.replace('filename="', f'filename="{folder}/')
    text = re.sub(r'<link name="(\w+)"\s*/>', rf'<link name="\1">{FRAME_INERTIAL}</link>', text)
    cylinder = f'<cylinder radius="{robot.cup_radius_m}" length="{robot.cup_length_m}"/>'
    centre = f'<origin xyz="0 0 {-robot.cup_length_m / 2}" rpy="0 0 0"/>'
    cup = f"""
    <link name="{CUP_LINK}">
        <visual>{centre}<geometry>{cylinder}</geometry></visual>
        <collision>{centre}<geometry>{cylinder}</geometry></collision>
        <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.05"/>
            <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
    </link>
    <joint name="tool0-{CUP_LINK}" type="fixed">
        <parent link="tool0"/><child link="{CUP_LINK}"/><origin xyz="0 0 {robot.cup_length_m}" rpy="0 0 0"/>
    </joint>
</robot>"""
    temporary = f"{path}.{os.getpid()}.tmp"
    with open(temporary, "w") as f:
        f.write(text.replace("</robot>", cup))
    os.replace(temporary, path)
    return path
