"""Straight TCP moves (descend, lift, release) as a few joint-space lines.

A short translation of the TCP is close to a straight line in joint space, and a phase-synchronised
Ruckig segment follows exactly that joint line. So the move is one segment when the joint line's TCP
stays within ``tolerance_m`` of the Cartesian line, checked at interior points; otherwise it is split at
the Cartesian midpoint (IK nearest the joint midpoint) and each half is checked again. Each split adds a
stop, so this trades a little cycle time for not needing Cartesian velocity profiles.
"""
from __future__ import annotations

import numpy as np

from .kinematics import IkFailure, Ur5eKinematics

_CHECK_FRACTIONS = (0.25, 0.5, 0.75)
"""Where along a joint line its TCP is compared with the Cartesian line."""


def line_waypoints(kin: Ur5eKinematics, q_start: np.ndarray, base_T_end: np.ndarray,
                   tolerance_m: float = 0.002, max_depth: int = 3) -> list[np.ndarray] | IkFailure:
    """Joint waypoints ``[q_1 ... q_end]`` (each (6,)) whose joint lines track the TCP line.

    The TCP moves from ``fk(q_start)`` to ``base_T_end`` with constant orientation (both 4x4 in the
    base frame). ``q_start`` itself is not in the list; an infinite ``tolerance_m`` gives the one joint
    line to the end. Fails when an end or split point has no IK.
    """
    base_T_start = kin.fk(q_start)
    q_end = kin.ik(base_T_end, q_start)
    if isinstance(q_end, IkFailure) or np.isinf(tolerance_m):
        return q_end if isinstance(q_end, IkFailure) else [q_end]
    return _split(kin, q_start, q_end, base_T_start[:3, 3], base_T_end, tolerance_m, max_depth)


def line_midpoint(kin: Ur5eKinematics, q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray | IkFailure:
    """Joints (6,) of the TCP halfway between its poses at ``q_a`` and ``q_b`` (6,) with ``q_b``'s
    orientation: where a straight TCP move from ``q_a`` to ``q_b`` is split, IK nearest the joint midpoint."""
    base_T_mid = kin.fk(q_b).copy()
    base_T_mid[:3, 3] = (kin.fk(q_a)[:3, 3] + base_T_mid[:3, 3]) / 2.0
    return kin.ik(base_T_mid, (q_a + q_b) / 2.0)


def _split(kin, q_a, q_b, p_a, base_T_b, tolerance_m, depth):
    """Waypoints after ``q_a`` up to ``q_b``, halving the TCP line while the joint line strays."""
    p_b = base_T_b[:3, 3]
    if depth == 0 or _deviation(kin, q_a, q_b, p_a, p_b) <= tolerance_m:
        return [q_b]
    base_T_mid = base_T_b.copy()
    base_T_mid[:3, 3] = (p_a + p_b) / 2.0
    q_mid = kin.ik(base_T_mid, (q_a + q_b) / 2.0)
    if isinstance(q_mid, IkFailure):
        return q_mid
    first = _split(kin, q_a, q_mid, p_a, base_T_mid, tolerance_m, depth - 1)
    if isinstance(first, IkFailure):
        return first
    second = _split(kin, q_mid, q_b, base_T_mid[:3, 3], base_T_b, tolerance_m, depth - 1)
    return second if isinstance(second, IkFailure) else first + second


def _deviation(kin, q_a, q_b, p_a, p_b) -> float:
    """Largest distance (m) of the joint line's TCP from the segment ``p_a p_b`` at the check points."""
    direction = p_b - p_a
    length2 = max(float(direction @ direction), 1e-12)
    worst = 0.0
    for f in _CHECK_FRACTIONS:
        p = kin.fk(q_a + f * (q_b - q_a))[:3, 3]
        s = np.clip((p - p_a) @ direction / length2, 0.0, 1.0)
        worst = max(worst, float(np.linalg.norm(p - (p_a + s * direction))))
    return worst
