"""4x4 homogeneous transforms to and from pybullet's (position, quaternion xyzw) poses.

`a_T_b` maps coordinates in frame b to frame a: p_a = a_T_b @ p_b (homogeneous, metres).
"""
import numpy as np
from scipy.spatial.transform import Rotation


def matrix_from_pose(position, quaternion_xyzw) -> np.ndarray:
    """(3,) position in m and (4,) unit quaternion xyzw to a (4, 4) float64 transform."""
    a_T_b = np.eye(4)
    a_T_b[:3, :3] = Rotation.from_quat(quaternion_xyzw).as_matrix()
    a_T_b[:3, 3] = position
    return a_T_b


def pose_from_matrix(a_T_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(4, 4) rigid transform to ((3,) position in m, (4,) quaternion xyzw), the form pybullet takes."""
    return a_T_b[:3, 3].copy(), Rotation.from_matrix(a_T_b[:3, :3]).as_quat()


def translation(xyz) -> np.ndarray:
    """A (4, 4) pure translation by (3,) metres."""
    a_T_b = np.eye(4)
    a_T_b[:3, 3] = xyz
    return a_T_b
