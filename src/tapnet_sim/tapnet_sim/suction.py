"""Contact-triggered vacuum gripper at the cup tip: activation fixes the touching box to the cup.

A real suction cup holds what it is pressed against; here activation looks for the nearest box whose surface
is within `RobotConfig.grip_distance_m` of the cup's face and, if there is one, adds a fixed constraint that
keeps the box where it was relative to the cup (`tip_T_box` at activation). The cup link is the whole
30 cm tool: a box pushed against its side is not sucked on (one that the tool dragged along from the
container once was, instead of the box under the cup, and was carried off and flung out of the cell). While held, the cup and the box do not
collide with each other (their contact would fight the constraint). Deactivation removes the constraint.
"""
from typing import Optional, Sequence

import numpy as np
import pybullet as p

from tapnet_sim.frames import matrix_from_pose, pose_from_matrix
from tapnet_sim.robot import Robot

HOLD_FORCE_N = 200.0
"""Largest force the constraint applies (N): ample for light cartons, finite so a stuck box cannot explode."""
FACE_DEPTH_M = 0.005
"""How far up the tool from its tip a box's nearest point may touch and still be on the cup's face (m):
the lip of a bellows cup; above it is the tool's side."""


class SuctionGripper:
    """The vacuum on the cup of `robot`; `box_bodies[i]` is the pybullet body of box id i."""

    def __init__(self, robot: Robot, box_bodies: Sequence[int]):
        self.robot = robot
        self.box_bodies = box_bodies
        self.held_box: Optional[int] = None
        """Id of the box held, None when nothing is."""
        self.tip_T_box: Optional[np.ndarray] = None
        """(4, 4) pose of the held box in the cup tip frame, fixed at activation; None when nothing is held."""
        self._constraint: Optional[int] = None

    @property
    def holding(self) -> bool:
        """Whether a box is held."""
        return self.held_box is not None

    @property
    def held_body(self) -> Optional[int]:
        """pybullet body of the held box, None when nothing is held."""
        return None if self.held_box is None else self.box_bodies[self.held_box]

    def activate(self) -> Optional[int]:
        """Switch the vacuum on; returns the id of the box now held, or None if no box touches the cup."""
        if self.holding:
            return self.held_box
        robot, client = self.robot, self.robot.client
        tip_T_world = np.linalg.inv(robot.world_T_tip())
        nearest, nearest_distance = None, np.inf
        for box_id, body in enumerate(self.box_bodies):
            points = p.getClosestPoints(robot.body, body, robot.config.robot.grip_distance_m,
                                        linkIndexA=robot.cup_link, physicsClientId=client)
            for point in points:
                on_face = (tip_T_world[:3, :3] @ np.asarray(point[5]) + tip_T_world[:3, 3])[2] >= -FACE_DEPTH_M
                if on_face and point[8] < nearest_distance:
                    nearest, nearest_distance = box_id, point[8]
        if nearest is None:
            return None
        body = self.box_bodies[nearest]
        world_T_box = matrix_from_pose(*p.getBasePositionAndOrientation(body, physicsClientId=client))
        self.tip_T_box = np.linalg.inv(robot.world_T_tip()) @ world_T_box
        position, orientation = pose_from_matrix(self.tip_T_box)
        self._constraint = p.createConstraint(
            robot.body, robot.cup_link, body, -1, p.JOINT_FIXED, (0, 0, 0), position, (0, 0, 0),
            parentFrameOrientation=orientation, physicsClientId=client)
        p.changeConstraint(self._constraint, maxForce=HOLD_FORCE_N, physicsClientId=client)
        p.setCollisionFilterPair(robot.body, body, robot.cup_link, -1, 0, physicsClientId=client)
        self.held_box = nearest
        return nearest

    def deactivate(self) -> Optional[int]:
        """Switch the vacuum off; returns the id of the box released, or None if nothing was held."""
        if not self.holding:
            return None
        robot, released = self.robot, self.held_box
        p.removeConstraint(self._constraint, physicsClientId=robot.client)
        p.setCollisionFilterPair(robot.body, self.box_bodies[released], robot.cup_link, -1, 1,
                                 physicsClientId=robot.client)
        self.held_box, self.tip_T_box, self._constraint = None, None, None
        return released
