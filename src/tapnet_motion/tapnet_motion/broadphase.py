"""Broad phase of the collision check: batched UR5e forward kinematics and oriented-box overlap, in numba.

Every collision part (a link's convex hull, the tool cylinder, the held box) is bounded by an oriented box
(OBB): its local axis-aligned bounding box carried along with the part. Two parts can only touch where
their OBBs overlap, so the narrow phase (coal's GJK, ``collision.py``) runs only on the (sample, part,
obstacle) triples and the self pairs whose OBBs overlap. The test is the separating-axis test of two boxes
(15 axes, Ericson, *Real-Time Collision Detection*, 4.4.1), padded by ``PAD_M`` so that rounding can only
add candidates, never drop one. A bounding sphere per ``CHUNK`` consecutive samples of a part first rules
out the obstacles far from that stretch of the motion.

Frames: poses are 4x4 in the world frame; the kinematic chain is the URDF's joint placements, every UR5e
joint turning about its own z. The kernels are self-contained in this file (numba's on-disk cache is
invalidated only by the file of the kernel itself).
"""
from __future__ import annotations

import numba
import numpy as np

PAD_M = 1e-6
"""Added to every half extent of the overlap tests, metres: rounding makes a candidate, never hides one."""
CHUNK = 8
"""Consecutive samples of a part bounded by one sphere in the first level of the test."""


@numba.njit(cache=True)
def part_poses(q: np.ndarray, world_T_base: np.ndarray, parent_T_joint: np.ndarray, part_joint: np.ndarray,
               joint_T_part: np.ndarray) -> np.ndarray:
    """``(n, parts, 4, 4)`` world poses of the parts at joints ``q`` (n, 6).

    ``parent_T_joint`` (6, 4, 4) are the joint placements, ``part_joint`` (parts,) the joint each part moves
    with (0: the base, j: joint j), ``joint_T_part`` (parts, 4, 4) the part's pose on it.
    """
    n, parts = q.shape[0], part_joint.shape[0]
    joints = np.empty((7, 4, 4))
    placed = np.empty((4, 4))
    out = np.empty((n, parts, 4, 4))
    for k in range(n):
        joints[0] = world_T_base
        for j in range(6):
            _mul(joints[j], parent_T_joint[j], placed)
            c, s = np.cos(q[k, j]), np.sin(q[k, j])
            for r in range(4):  # placed @ rot_z(q_j)
                joints[j + 1, r, 0] = c * placed[r, 0] + s * placed[r, 1]
                joints[j + 1, r, 1] = c * placed[r, 1] - s * placed[r, 0]
                joints[j + 1, r, 2] = placed[r, 2]
                joints[j + 1, r, 3] = placed[r, 3]
        for p in range(parts):
            _mul(joints[part_joint[p]], joint_T_part[p], out[k, p])
    return out


@numba.njit(cache=True)
def candidates(poses: np.ndarray, local_centre: np.ndarray, half: np.ndarray, allowed: np.ndarray,
               obstacle_R: np.ndarray, obstacle_p: np.ndarray, obstacle_half: np.ndarray,
               self_pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The (sample, part, other) triples whose OBBs overlap, grouped by pair and in time within a group.

    ``poses`` (n, parts, 4, 4) from ``part_poses``; ``local_centre`` and ``half`` (parts, 3) each part's
    box in its own frame; ``allowed`` (parts, obstacles) the part-obstacle pairs to test at all; obstacles
    as rotations (o, 3, 3), centres (o, 3) and half extents (o, 3); ``self_pairs`` (m, 2) part indices.
    Returns ``(samples, parts, others, starts)``: ``others`` is an obstacle index, or ``-1 - i`` for self
    pair ``i`` (then ``parts`` holds its first part); ``starts`` the index where each group begins.
    """
    n, parts, count = poses.shape[0], poses.shape[1], obstacle_p.shape[0]
    centres = np.empty((n, parts, 3))
    radius = np.empty(parts)
    for p in range(parts):
        radius[p] = np.sqrt(half[p, 0] ** 2 + half[p, 1] ** 2 + half[p, 2] ** 2) + PAD_M
        for k in range(n):
            for i in range(3):
                centres[k, p, i] = poses[k, p, i, 3] + (poses[k, p, i, 0] * local_centre[p, 0]
                                                        + poses[k, p, i, 1] * local_centre[p, 1]
                                                        + poses[k, p, i, 2] * local_centre[p, 2])
    chunks = (n + CHUNK - 1) // CHUNK
    reach = np.empty(chunks)
    out = np.empty((max(64, 4 * n), 3), dtype=np.int64)
    starts = np.empty(parts * count + self_pairs.shape[0] + 1, dtype=np.int64)
    size, groups = 0, 0
    for p in range(parts):
        for c in range(chunks):
            middle = min(c * CHUNK + CHUNK // 2, n - 1)
            spread = 0.0
            for k in range(c * CHUNK, min(c * CHUNK + CHUNK, n)):
                spread = max(spread, _distance(centres[k, p], centres[middle, p]))
            reach[c] = spread + radius[p]
        for o in range(count):
            if not allowed[p, o]:
                continue
            group = size
            for c in range(chunks):
                middle = min(c * CHUNK + CHUNK // 2, n - 1)
                if _point_box_gap2(centres[middle, p], obstacle_R[o], obstacle_p[o], obstacle_half[o]) > reach[c] ** 2:
                    continue
                for k in range(c * CHUNK, min(c * CHUNK + CHUNK, n)):
                    if _boxes_overlap(poses[k, p], centres[k, p], half[p], obstacle_R[o], obstacle_p[o],
                                      obstacle_half[o]):
                        out = _append(out, size, k, p, o)
                        size += 1
            if size > group:
                starts[groups] = group
                groups += 1
    for i in range(self_pairs.shape[0]):
        a, b = self_pairs[i, 0], self_pairs[i, 1]
        group = size
        for k in range(n):
            if (_distance(centres[k, a], centres[k, b]) <= radius[a] + radius[b]
                    and _boxes_overlap(poses[k, a], centres[k, a], half[a], poses[k, b], centres[k, b], half[b])):
                out = _append(out, size, k, a, -1 - i)
                size += 1
        if size > group:
            starts[groups] = group
            groups += 1
    return out[:size, 0].copy(), out[:size, 1].copy(), out[:size, 2].copy(), starts[:groups].copy()


@numba.njit(cache=True)
def _append(out: np.ndarray, size: int, k: int, p: int, other: int) -> np.ndarray:
    """``out`` (capacity, 3) with row ``size`` set to the triple, grown twice over when full."""
    if size == out.shape[0]:
        grown = np.empty((2 * size, 3), dtype=np.int64)
        grown[:size] = out
        out = grown
    out[size, 0], out[size, 1], out[size, 2] = k, p, other
    return out


@numba.njit(cache=True)
def _distance(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two points (3,)."""
    return np.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


@numba.njit(cache=True)
def _mul(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = a @ b`` for 4x4 matrices."""
    for r in range(4):
        for c in range(4):
            out[r, c] = a[r, 0] * b[0, c] + a[r, 1] * b[1, c] + a[r, 2] * b[2, c] + a[r, 3] * b[3, c]


@numba.njit(cache=True)
def _point_box_gap2(point: np.ndarray, box_R: np.ndarray, box_p: np.ndarray, box_half: np.ndarray) -> float:
    """Squared distance from ``point`` (3,) to an oriented box (rotation, centre, half extents); 0 inside."""
    gap2 = 0.0
    for i in range(3):
        local = ((point[0] - box_p[0]) * box_R[0, i] + (point[1] - box_p[1]) * box_R[1, i]
                 + (point[2] - box_p[2]) * box_R[2, i])
        outside = max(abs(local) - box_half[i] - PAD_M, 0.0)
        gap2 += outside * outside
    return gap2


@numba.njit(cache=True)
def _boxes_overlap(a_R: np.ndarray, a_p: np.ndarray, a_half: np.ndarray,
                   b_R: np.ndarray, b_p: np.ndarray, b_half: np.ndarray) -> bool:
    """Whether two oriented boxes (rotation (3, 3) or the pose (4, 4) holding it, centre (3,), half extents
    (3,), world frame) overlap or touch: no separating axis among the 3 + 3 face normals and the 9 edge
    cross products."""
    R = np.empty((3, 3))
    absR = np.empty((3, 3))
    t = np.empty(3)
    ha0, ha1, ha2 = a_half[0] + PAD_M, a_half[1] + PAD_M, a_half[2] + PAD_M
    hb0, hb1, hb2 = b_half[0] + PAD_M, b_half[1] + PAD_M, b_half[2] + PAD_M
    for i in range(3):
        t[i] = (b_p[0] - a_p[0]) * a_R[0, i] + (b_p[1] - a_p[1]) * a_R[1, i] + (b_p[2] - a_p[2]) * a_R[2, i]
        for j in range(3):
            R[i, j] = a_R[0, i] * b_R[0, j] + a_R[1, i] * b_R[1, j] + a_R[2, i] * b_R[2, j]
            absR[i, j] = abs(R[i, j]) + 1e-9  # near-parallel edges: a cross product near zero stays sound
    ha = (ha0, ha1, ha2)
    hb = (hb0, hb1, hb2)
    for i in range(3):
        if abs(t[i]) > ha[i] + hb0 * absR[i, 0] + hb1 * absR[i, 1] + hb2 * absR[i, 2]:
            return False
    for j in range(3):
        if abs(t[0] * R[0, j] + t[1] * R[1, j] + t[2] * R[2, j]) > (
                ha0 * absR[0, j] + ha1 * absR[1, j] + ha2 * absR[2, j] + hb[j]):
            return False
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            ra = ha[i1] * absR[i2, j] + ha[i2] * absR[i1, j]
            rb = hb[j1] * absR[i, j2] + hb[j2] * absR[i, j1]
            if abs(t[i2] * R[i1, j] - t[i1] * R[i2, j]) > ra + rb:
                return False
    return True
