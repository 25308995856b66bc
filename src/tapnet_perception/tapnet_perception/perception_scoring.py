"""Scoring perception against ground truth: which boxes could be seen, matching, size/yaw/precedence errors.

Kept apart from the benchmark driver so that it needs no simulator: ground truth is plain arrays
(sizes ``(n, 3)`` m, poses ``(n, 4, 4)``, a per-pixel box-id image).

* A box has a *free top* when at least ``FREE_TOP_FRACTION`` of a grid of points on its most upward face
  project into the image onto its own pixels (nothing in front, inside the view). The segmentation alone
  decides it: a box cannot hide its own upward face from a camera above it, and the measured depth is
  not ground truth. (Comparing the measured depth with each point's depth to 5 mm, as before, counted
  no box free once the depth noise, about 5 mm at the source camera's 1.7 m, was on.)
* A detection is *correct* when the centre of the seen part of its top, just under the surface
  (``TOP_PROBE_DEPTH_M``), lies inside a true box (grown by ``MATCH_MARGIN_M``); each true box takes at
  most one detection, the nearest. The seen top is what a detection is made of; the cuboid's centre also
  depends on its hidden extents (estimated down to whatever it rests on, or under what covers it), and
  matching by the centre let a wrong hidden height move a correct top's match into the box underneath,
  turning one estimate error into a miss, a false detection and a wrongly attributed set of precedence
  edges. Hidden extents are scored where they matter, in the
  precedence edges and in ``estimated`` extent errors. Precision counts correct detections among all
  detections not cut by the image border; recall counts free-top boxes that got a detection.
* Size error compares each detected extent with the true extent of the axis it is most parallel to; yaw
  error is the angle between the detected X axis and that true axis, in the top plane, modulo 180 degrees
  (the rectangle's symmetry) and so at most 90.
* Precedence edges are compared as (kind, blocker, blocked, blocked face's outward direction mapped to
  the true box's axis and side), over the matched boxes, and counted by kind (``EDGE_KINDS``: MB, the
  three access blocks, and the floor self-edges apart from ZAB), so that a summary shows which
  relation the errors are in.
"""
from __future__ import annotations

import numpy as np

from .oriented_precedence import OrientedPrecedenceConfig, extract_oriented_precedence
from .precedence import AB_KINDS

FREE_TOP_FRACTION = 0.95
"""Share of a top's sample points that must be seen for the top to count as free."""
MATCH_MARGIN_M = 0.01
"""A detection's top centre may lie this far outside the true box and still match it (m)."""
TOP_PROBE_DEPTH_M = 0.005
"""A detection is matched by the point this far under the centre of its top face (m)."""


def free_tops(sizes, poses, box_ids, K, world_T_camera) -> np.ndarray:
    """``(n,)`` bool: which true boxes show their whole most upward face to the camera.

    ``box_ids`` ``(H, W)``: the true box seen at each pixel, -1 none.
    """
    camera_T_world = np.linalg.inv(world_T_camera)
    height, width = box_ids.shape
    grid = (np.arange(8) + 0.5) / 8 - 0.5
    free = np.zeros(len(sizes), bool)
    for k, (size, pose) in enumerate(zip(sizes, poses)):
        up = int(np.argmax(np.abs(pose[2, :3])))
        u_axis, v_axis = [a for a in range(3) if a != up]
        local = np.zeros((64, 3))
        local[:, u_axis] = np.repeat(grid, 8) * size[u_axis] * 0.95
        local[:, v_axis] = np.tile(grid, 8) * size[v_axis] * 0.95
        local[:, up] = np.sign(pose[2, up]) * size[up] / 2
        camera = (local @ pose[:3, :3].T + pose[:3, 3]) @ camera_T_world[:3, :3].T + camera_T_world[:3, 3]
        u = np.rint(K[0, 0] * camera[:, 0] / camera[:, 2] + K[0, 2]).astype(int)
        v = np.rint(K[1, 1] * camera[:, 1] / camera[:, 2] + K[1, 2]).astype(int)
        inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
        seen = np.zeros(64, bool)
        seen[inside] = box_ids[v[inside], u[inside]] == k
        free[k] = seen.mean() >= FREE_TOP_FRACTION
    return free


def match(true_sizes, true_poses, seen_top_centres, top_normals) -> np.ndarray:
    """``(m,)`` int: the true box each detection matches, -1 for none (one detection a true box at most).

    Detections are given by the ``(m, 3)`` centres of their seen tops and the tops' ``(m, 3)`` normals.
    """
    candidates = []
    for d, (centre, normal) in enumerate(zip(seen_top_centres, top_normals)):
        top = np.asarray(centre) - TOP_PROBE_DEPTH_M * np.asarray(normal)
        for t, (size, true_pose) in enumerate(zip(true_sizes, true_poses)):
            local = true_pose[:3, :3].T @ (top - true_pose[:3, 3])
            if np.all(np.abs(local) <= np.asarray(size) / 2 + MATCH_MARGIN_M):
                candidates.append((float(np.linalg.norm(local)), d, t))
    matched = -np.ones(len(seen_top_centres), int)
    taken = set()
    for _, d, t in sorted(candidates):
        if matched[d] < 0 and t not in taken:
            matched[d] = t
            taken.add(t)
    return matched


def axis_map(detected_pose, true_pose) -> tuple[np.ndarray, np.ndarray]:
    """For each detected local axis, the true axis most parallel to it ``(3,)`` and the sign ``(3,)``."""
    dots = detected_pose[:3, :3].T @ true_pose[:3, :3]  # [detected axis, true axis]
    order = np.full(3, -1)
    for _ in range(3):  # greedy assignment by |cos|, so the map is a permutation
        free = np.abs(dots).copy()
        free[order >= 0] = -1
        free[:, order[order >= 0]] = -1
        d, t = np.unravel_index(np.argmax(free), free.shape)
        order[d] = t
    return order, np.sign(dots[np.arange(3), order])


def size_and_yaw_errors(detected_size, detected_pose, true_size, true_pose) -> tuple[np.ndarray, float, float]:
    """Absolute extent errors ``(3,)`` (m, detected axis order), yaw error and tilt error (degrees)."""
    order, _ = axis_map(detected_pose, true_pose)
    errors = np.abs(np.asarray(detected_size) - np.asarray(true_size)[order])
    z = detected_pose[:3, 2]
    x_true = true_pose[:3, order[0]]
    x_true_in_plane = x_true - (x_true @ z) * z
    x_true_in_plane /= np.linalg.norm(x_true_in_plane)
    yaw = np.degrees(np.arccos(np.clip(abs(float(detected_pose[:3, 0] @ x_true_in_plane)), 0, 1)))
    tilt = np.degrees(np.arccos(np.clip(abs(float(z @ true_pose[:3, order[2]])), 0, 1)))
    return errors, float(yaw), float(tilt)


def edge_set(prec, poses, to_true, true_poses) -> set:
    """Edges of ``prec`` as comparable tuples in true-box terms; ``to_true[k]`` names box k's true box."""
    out = set()
    n = prec.n
    for i in range(n):
        for j in range(n):
            if prec.mb[i, j] and to_true[i] >= 0 and to_true[j] >= 0:
                out.add(("MB", int(to_true[j]), int(to_true[i]), -1, -1))
    for i, axis, side, j in zip(*np.nonzero(prec.ab)):
        if to_true[i] < 0 or to_true[j] < 0:
            continue
        if true_poses is None:
            true_axis, true_side = axis, side
        else:
            order, signs = axis_map(poses[i], true_poses[to_true[i]])
            true_axis = int(order[axis])
            true_side = int(side) if signs[axis] > 0 else 1 - int(side)
        out.add((AB_KINDS[true_axis], int(to_true[j]), int(to_true[i]), true_axis, true_side))
    return out


EDGE_KINDS = ("MB", "XAB", "YAB", "ZAB", "self")
"""Kinds the precedence score is broken down by: the four of the paper, with ZAB's floor self-edges apart."""


def edge_kind(edge: tuple) -> str:
    """Kind of an ``edge_set`` tuple: its own kind, or "self" for a self-edge (blocker = blocked box)."""
    return "self" if edge[1] == edge[2] else edge[0]


def precedence_counts(true_sizes, true_poses, detected_sizes, detected_poses, matched, support_z,
                      relevant, config: OrientedPrecedenceConfig = OrientedPrecedenceConfig()) -> dict:
    """True positive, false positive and false negative edge counts of one scene, by kind.

    Returns ``{kind: [tp, fp, fn]}`` over ``EDGE_KINDS``; the scene's totals are the sums.
    ``relevant`` ``(n,)`` bool: true boxes whose edges perception is expected to find (the seen ones).
    A detection that matches no true box makes its edges false positives.
    """
    truth = extract_oriented_precedence(true_sizes, true_poses, support_z, config)
    true_edges = edge_set(truth, true_poses, np.where(relevant, np.arange(len(true_sizes)), -1), None)
    if len(detected_sizes):
        detected = extract_oriented_precedence(detected_sizes, detected_poses, support_z, config)
        unmatched = np.where(matched < 0, len(true_sizes) + np.arange(len(matched)), matched)
        pseudo_true = np.concatenate([true_poses, np.asarray(detected_poses)])
        found = edge_set(detected, np.asarray(detected_poses), unmatched, pseudo_true)
    else:
        found = set()
    found = {e for e in found if e[1] >= len(true_sizes) or e[2] >= len(true_sizes)
             or (relevant[e[1]] and relevant[e[2]])}
    counts = {}
    for kind in EDGE_KINDS:
        kind_found = {e for e in found if edge_kind(e) == kind}
        kind_true = {e for e in true_edges if edge_kind(e) == kind}
        tp = len(kind_found & kind_true)
        counts[kind] = [tp, len(kind_found) - tp, len(kind_true) - tp]
    return counts
