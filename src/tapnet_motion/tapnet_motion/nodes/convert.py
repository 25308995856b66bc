"""Messages of the executor to and from the motion planner's types; the phases of a pick and place.

No algorithm: poses are 4x4 matrices in metres, joint vectors (6,) radians. The planner's segment names map
onto the seven phases ExecutePickPlace reports.
"""
from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Pose
from scipy.spatial.transform import Rotation
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

PHASES = ("approach", "grasp", "lift", "transfer", "place", "release", "retreat")
"""ExecutePickPlace feedback phases, in order."""
PHASE_OF_SEGMENT = {"approach": "approach", "descend": "approach", "grasp": "grasp", "lift": "lift", "raise": "lift",
                    "transfer": "transfer", "lower": "place", "place": "place", "release": "release",
                    "retreat": "retreat"}
"""The planner's segment names (planner.py) to phases."""
JOINT_NAMES = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
               "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")


def pose_to_matrix(pose: Pose) -> np.ndarray:
    """geometry_msgs/Pose to (4, 4)."""
    q = pose.orientation
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    T[:3, 3] = (pose.position.x, pose.position.y, pose.position.z)
    return T


def vector(v) -> np.ndarray:
    """geometry_msgs/Vector3 to (3,)."""
    return np.array([v.x, v.y, v.z], dtype=float)


def matrix_to_pose(T: np.ndarray) -> Pose:
    """(4, 4) rigid transform to geometry_msgs/Pose."""
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in T[:3, 3])
    x, y, z, w = Rotation.from_matrix(np.asarray(T)[:3, :3]).as_quat()
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = float(x), float(y), float(z), float(w)
    return pose


def joint_trajectory(times_s: np.ndarray, q: np.ndarray) -> JointTrajectory:
    """(k,) times from the start and (k, 6) positions as a trajectory_msgs/JointTrajectory."""
    msg = JointTrajectory(joint_names=list(JOINT_NAMES))
    for t, q_t in zip(times_s, q):
        seconds = int(t)
        msg.points.append(JointTrajectoryPoint(positions=[float(v) for v in q_t], time_from_start=Duration(
            sec=seconds, nanosec=int(round((float(t) - seconds) * 1e9)) % 1_000_000_000)))
    return msg


def vacuum_parts(names: list[str], durations: list[float], t_s: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """The three parts of a sampled chain between vacuum switches: ``(what, sample mask)`` for 'to grasp'
    (up to the grasp dwell's end), 'holding' (to the release dwell's start) and 'after release'."""
    ends = np.cumsum(durations)
    t_grasp = ends[names.index("grasp")]
    t_release = ends[names.index("release")] - durations[names.index("release")]
    bounds = (("to grasp", 0.0, t_grasp), ("holding", t_grasp, t_release), ("after release", t_release, ends[-1]))
    return [(what, (t_s >= t0 - 1e-9) & (t_s <= t1 + 1e-9)) for what, t0, t1 in bounds]


def back_out(names: list[str], durations: list[float], t_s: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(times from 0, positions)`` of a sampled chain's way to the grasp played backwards: from the grasp
    dwell's start up the descent and back along the approach to where the chain began."""
    t1 = (np.cumsum(durations) - np.asarray(durations))[names.index("grasp")]
    mask = t_s <= t1 + 1e-9
    return t1 - t_s[mask][::-1], q[mask][::-1]


def phase_at(names: list[str], durations: list[float], t_s: float) -> str:
    """The phase the chain is in at time ``t_s`` from its start."""
    k = int(np.searchsorted(np.cumsum(durations), t_s, side="right"))
    return PHASE_OF_SEGMENT.get(names[min(k, len(names) - 1)], "transfer")
