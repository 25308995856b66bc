"""Grasp planning, Pinocchio inverse kinematics and Ruckig trajectories for a UR5e with a vacuum gripper."""
