"""UR5e forward and inverse kinematics: Pinocchio model from airo-models' URDF, analytic IK seeds.

Frames: ``base`` is ROS ``base_link`` of the URDF (x forward, z up); ``tool0`` is the flange frame of the
URDF; ``tcp`` is the suction cup's contact point, ``tool_offset_m`` along tool0's z-axis, with tool0's
axes (z points out of the flange, into the grasped face). Poses are 4x4 homogeneous matrices in metres,
joint vectors are ``(6,)`` radians in URDF order (shoulder_pan ... wrist_3).

ur-analytic-ik works in UR's controller base frame, which is ``base_link`` turned 180 degrees about z;
``BASE_T_UIK`` converts. Its 8 closed-form solutions are wrapped into the joint limits by whole turns
(the UR5e joints span +-360 degrees, the elbow +-180) and the one nearest the seed wins.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import airo_models
import numba
import numpy as np
import pinocchio as pin
import ur_analytic_ik

BASE_T_UIK = np.diag([-1.0, -1.0, 1.0, 1.0])
"""ROS ``base_link`` <- ur-analytic-ik base: a half turn about z (its own inverse)."""

TWO_PI = 2.0 * np.pi

TOOL0_FRAME = "tool0"
TCP_FRAME = "tcp"


@dataclass(frozen=True)
class KinematicsConfig:
    """The arm model and the IK acceptance test."""

    tool_offset_m: float = 0.30
    """Flange (tool0) to the suction cup's contact point along tool0 z, metres: the simulator's cup."""
    position_tol_m: float = 1e-5
    """An IK answer is accepted when its TCP is within this distance of the target, metres."""
    rotation_tol_rad: float = 1e-5
    """... and its orientation within this angle of the target, radians."""
    dls_iterations: int = 20
    """Damped-least-squares polish steps after the analytic seed (only used when the seed misses tol)."""
    dls_damping: float = 1e-6
    """Damping of the polish, ``dq = -J^T (J J^T + damp I)^-1 err``."""


@dataclass(frozen=True)
class IkFailure:
    """No joint solution for a pose; ``reason`` says why in words."""

    reason: str


class Ur5eKinematics:
    """UR5e model with a suction cup TCP: FK of any frame, IK of the TCP closest to a seed."""

    def __init__(self, config: KinematicsConfig = KinematicsConfig()):
        self.config = config
        self.urdf_path = airo_models.get_urdf_path("ur5e")
        self.model = pin.buildModelFromUrdf(self.urdf_path)
        tool0 = self.model.getFrameId(TOOL0_FRAME)
        tool0_M_tcp = pin.SE3(np.eye(3), np.array([0.0, 0.0, config.tool_offset_m]))
        parent = self.model.frames[tool0]
        self.model.addFrame(
            pin.Frame(TCP_FRAME, parent.parentJoint, tool0, parent.placement * tool0_M_tcp, pin.FrameType.OP_FRAME)
        )
        self.data = self.model.createData()
        self.tcp_id = self.model.getFrameId(TCP_FRAME)
        self.tool0_T_tcp = tool0_M_tcp.homogeneous
        self.tcp_T_tool0 = tool0_M_tcp.inverse().homogeneous

    @cached_property
    def lower(self) -> np.ndarray:
        """``(6,)`` lower joint limits from the URDF, radians."""
        return self.model.lowerPositionLimit.copy()

    @cached_property
    def upper(self) -> np.ndarray:
        """``(6,)`` upper joint limits from the URDF, radians."""
        return self.model.upperPositionLimit.copy()

    def fk(self, q: np.ndarray, frame: str = TCP_FRAME) -> np.ndarray:
        """``base_T_frame`` (4x4) at joints ``q`` (6,)."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.data.oMf[self.model.getFrameId(frame)].homogeneous

    def within_limits(self, q: np.ndarray) -> bool:
        """Whether ``q`` (6,) lies inside the URDF joint limits."""
        return bool(np.all(q >= self.lower) and np.all(q <= self.upper))

    def ik_all(self, base_T_tcp: np.ndarray, q_seed: np.ndarray) -> list[np.ndarray]:
        """All analytic solutions for ``base_T_tcp``, each shifted by whole turns nearest ``q_seed``.

        Returns up to 8 ``(6,)`` arrays inside the joint limits, sorted by distance to the seed
        (Euclidean in joint space, radians). Empty when the pose is out of reach.
        """
        uik_T_tool0 = BASE_T_UIK @ base_T_tcp @ self.tcp_T_tool0
        raw = ur_analytic_ik.ur5e.inverse_kinematics(np.ascontiguousarray(uik_T_tool0))
        if not raw:
            return []
        return list(_wrapped_nearest(np.array(raw), np.asarray(q_seed, dtype=float), self.lower, self.upper))

    def branch(self, q: np.ndarray) -> tuple[int, int, int]:
        """The closed-form IK branch ``(shoulder, elbow, wrist)`` that ``q`` (6,) lies on, each +-1.

        ``shoulder`` is +1 where the wrist-1 centre lies ahead along the pan direction (the arm reaches
        out, not back over its base); ``elbow`` is +1 with the elbow above the shoulder-wrist line (elbow
        up, whichever the shoulder); ``wrist`` is the sign of ``sin(q[4])``. Along a motion that stays
        clear of singularities the branch does not change.
        """
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        wrist_1 = self.data.oMi[4].translation
        shoulder = 1 if wrist_1[0] * np.cos(q[0]) + wrist_1[1] * np.sin(q[0]) >= 0.0 else -1
        elbow = 1 if np.sin(q[2]) * shoulder >= 0.0 else -1
        return shoulder, elbow, 1 if np.sin(q[4]) >= 0.0 else -1

    def ik_branch(self, base_T_tcp: np.ndarray, branch: tuple[int, int, int],
                  q_seed: np.ndarray) -> np.ndarray | IkFailure:
        """The joint solution (6,) for ``base_T_tcp`` on ``branch`` (see ``branch``) closest to ``q_seed``."""
        q_seed = np.asarray(q_seed, dtype=float)
        candidates = self.ik_all(base_T_tcp, q_seed)
        if not candidates:
            return self.ik(base_T_tcp, q_seed)
        for q in candidates:
            if self.branch(q) == branch:
                q = self._polish(q, pin.SE3(base_T_tcp))
                if q is not None and self.within_limits(q):
                    return q
        return IkFailure(f"pose out of reach on IK branch {branch} (shoulder, elbow, wrist)")

    def ik(self, base_T_tcp: np.ndarray, q_seed: np.ndarray) -> np.ndarray | IkFailure:
        """The joint solution (6,) for ``base_T_tcp`` closest to ``q_seed``, or why there is none."""
        q_seed = np.asarray(q_seed, dtype=float)
        candidates = self.ik_all(base_T_tcp, q_seed)
        if not candidates:
            reach = np.linalg.norm((base_T_tcp @ self.tcp_T_tool0)[:3, 3] - [0.0, 0.0, 0.1625])
            return IkFailure(f"pose out of reach: no analytic solution within joint limits "
                             f"(flange {reach:.3f} m from the shoulder)")
        for q in candidates:
            q = self._polish(q, pin.SE3(base_T_tcp))
            if q is not None and self.within_limits(q):
                return q
        return IkFailure("analytic solutions do not meet the IK tolerance (near a singularity)")

    def _polish(self, q: np.ndarray, oMdes: pin.SE3) -> np.ndarray | None:
        """Damped least squares on the TCP error, as in Pinocchio's inverse-kinematics example."""
        for _ in range(self.config.dls_iterations + 1):
            pin.framesForwardKinematics(self.model, self.data, q)
            iMd = self.data.oMf[self.tcp_id].actInv(oMdes)
            err = pin.log(iMd).vector
            if (np.linalg.norm(err[:3]) < self.config.position_tol_m
                    and np.linalg.norm(err[3:]) < self.config.rotation_tol_rad):
                return q
            J = pin.computeFrameJacobian(self.model, self.data, q, self.tcp_id)
            J = -np.dot(pin.Jlog6(iMd.inverse()), J)
            v = -J.T.dot(np.linalg.solve(J.dot(J.T) + self.config.dls_damping * np.eye(6), err))
            q = pin.integrate(self.model, q, v)
        return None


@numba.njit(cache=True)
def _wrapped_nearest(q: np.ndarray, q_seed: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Solutions ``q`` (k, 6) each shifted by the whole turns nearest ``q_seed`` (6,), then into
    ``[lower, upper]`` where a turn fits; those inside the limits (non-finite rows dropped), nearest the
    seed first (Euclidean in joint space)."""
    kept = np.empty_like(q)
    cost = np.empty(q.shape[0])
    count = 0
    for i in range(q.shape[0]):
        inside, d2 = True, 0.0
        for j in range(6):
            v = q[i, j] + TWO_PI * np.round((q_seed[j] - q[i, j]) / TWO_PI)
            if v > upper[j]:
                v -= TWO_PI
            elif v < lower[j]:
                v += TWO_PI
            if not lower[j] <= v <= upper[j]:  # also False for NaN
                inside = False
            kept[count, j] = v
            d2 += (v - q_seed[j]) ** 2
        if inside:
            cost[count] = d2
            count += 1
    order = np.argsort(cost[:count], kind="mergesort")
    return kept[:count][order]
