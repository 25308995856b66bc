"""Precedence graph of boxes in any pose, from perception's estimates (paper sec. 3.1, Fig. 3b-c).

Same output as ``precedence.extract_precedence`` (a ``Precedence``, ``ab[i, axis, side, j]`` over box i's
*local* axes, ``mb[i, j]`` the edge j -> i), so ``accessible_axes``, ``state_precedence`` and ``edges``
work unchanged on it. Geometry in world metres, boxes as oriented boxes (centre, rotation, size):

* MB j -> i: the top-view projections of i and j overlap (convex polygon intersection of their projected
  corners, at least ``min_overlap_m2``) and somewhere in that overlap j's underside is at or above i's
  upper side. Vertical lines through a few points of the overlap are clipped against both boxes, so a
  box leaning on another counts as above it where it lies on it, not by its lowest corner elsewhere.
* XAB / YAB / ZAB j -> i, face (axis, side): j overlaps the *access volume* of that face, the face
  extruded outward by the gripper clearance, tested as two oriented boxes with the separating-axis test.
  Both are shrunk by ``contact_tolerance_m`` across the face so that neighbours touching i's other
  sides, or estimates a millimetre off, do not count.
* Self-edge: a box standing on the support plane (its lowest corner within ``support_tolerance_m``)
  cannot be reached from its bottom, the face whose outward normal points most downward.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .precedence import Precedence

_CORNER_SIGNS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)


@dataclass(frozen=True)
class OrientedPrecedenceConfig:
    """Tolerances of oriented precedence; metres."""

    gripper_clearance_m: float = 0.04
    """Depth of a face's access volume: 10 grid units at 4 mm, the packing core's default width."""
    contact_tolerance_m: float = 0.003
    """Overlaps thinner than this are contacts or estimation error, not blocks."""
    support_tolerance_m: float = 0.005
    """A box whose lowest corner is this close to the support plane stands on it."""
    min_overlap_m2: float = 1e-4
    """Top-view overlaps smaller than this (1 cm^2) do not make an MB edge."""


def extract_oriented_precedence(sizes: np.ndarray, world_T_boxes: np.ndarray, support_z: float,
                                config: OrientedPrecedenceConfig = OrientedPrecedenceConfig()) -> Precedence:
    """Precedence of ``n`` oriented boxes: ``sizes`` ``(n, 3)`` m along local axes, poses ``(n, 4, 4)``."""
    sizes = np.asarray(sizes, float).reshape(-1, 3)
    poses = np.asarray(world_T_boxes, float).reshape(-1, 4, 4)
    n = len(sizes)
    rotations, centres, halves = poses[:, :3, :3], poses[:, :3, 3], sizes / 2
    clearance = np.full((n, n), -np.inf)
    for i in range(n):
        for j in range(n):
            if i != j:
                clearance[i, j] = _clearance(j, i, rotations, centres, halves, config)
    mb = clearance >= -config.contact_tolerance_m
    # Two boxes cannot each lie on the other; perceived boxes whose estimated extents cut into each other
    # can look so, and the pair would block each other for ever: the one that lies higher over the other wins.
    mb &= ~(mb.T & (clearance.T > clearance))
    ab = np.zeros((n, 3, 2, n), bool)
    g, tol = config.gripper_clearance_m, config.contact_tolerance_m
    for i in range(n):
        for axis in range(3):
            for side in range(2):
                normal = rotations[i][:, axis] * (2 * side - 1)
                half = halves[i] - tol
                half[axis] = g / 2
                centre = centres[i] + normal * (halves[i][axis] + g / 2)
                hit = _obb_overlap(rotations[i], centre, half, rotations, centres, np.maximum(halves - tol, 0))
                hit[i] = False
                ab[i, axis, side] = hit
    corners_z = np.einsum("nij,nkj->nki", rotations, _CORNER_SIGNS[None] * halves[:, None])[..., 2] + centres[:, None, 2]
    for i in np.flatnonzero(corners_z.min(axis=1) <= support_z + config.support_tolerance_m):
        axis = int(np.argmax(np.abs(rotations[i][2])))
        side = 0 if rotations[i][2, axis] > 0 else 1
        ab[i, axis, side, i] = True
    return Precedence(mb=mb, ab=ab)


FOOTPRINT_MERGE_M = 1e-4
"""Hull corners of a footprint closer than this are one corner. A box standing nearly upright projects each
top corner a few hundredths of a millimetre from the bottom corner under it, and ``cv2.intersectConvexConvex``
finds no overlap at all with a polygon holding such a sliver edge: boxes resting squarely on others had no
MB edge (in the simulator's true scenes too)."""


def _footprint(rotation, centre, half) -> np.ndarray:
    """(k, 2) float32 convex hull of the box's corners projected on the world xy plane, corners closer than
    ``FOOTPRINT_MERGE_M`` merged."""
    corners = (_CORNER_SIGNS * half) @ rotation.T + centre
    hull = cv2.convexHull(corners[:, :2].astype(np.float32)).reshape(-1, 2)
    apart = np.linalg.norm(hull - np.roll(hull, 1, axis=0), axis=1) >= FOOTPRINT_MERGE_M
    return hull[apart] if apart.sum() >= 3 else hull


def _vertical_span(xy: np.ndarray, rotation, centre, half) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest z ``(m,)`` where vertical lines through ``xy`` ``(m, 2)`` cross the box (NaN: miss)."""
    origin = np.column_stack([xy, np.zeros(len(xy))]) - centre
    start = origin @ rotation  # local coordinates at z = 0
    direction = rotation[2]  # local coordinates of world +z
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - start) / direction
        t2 = (half - start) / direction
    parallel = np.abs(direction) < 1e-12
    inside = np.abs(start) <= half
    lo = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2)).max(axis=1)
    hi = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2)).min(axis=1)
    miss = lo > hi
    return np.where(miss, np.nan, lo), np.where(miss, np.nan, hi)


def _clearance(j, i, rotations, centres, halves, config) -> float:
    """How far box j's underside lies above box i's top where their top views overlap, at best (m; -inf
    without an overlap): j lies at least partly over i when it is at least minus the contact tolerance.

    Only where j reaches higher than the plane of i's upward face: a box lying on another always does, and
    perceived boxes whose guessed extents cut into each other otherwise made a lower one lie on a higher one
    where it poked into its side (in the cell a tall guess of a box beside a measured one blocked the
    measured one, and nothing else was free)."""
    area, overlap = cv2.intersectConvexConvex(_footprint(rotations[j], centres[j], halves[j]),
                                              _footprint(rotations[i], centres[i], halves[i]))
    if area < config.min_overlap_m2 or overlap is None:
        return -np.inf
    polygon = overlap.reshape(-1, 2).astype(float)
    middle = polygon.mean(axis=0)
    samples = np.vstack([middle, middle + 0.8 * (polygon - middle)])
    j_low, j_high = _vertical_span(samples, rotations[j], centres[j], halves[j])
    _, i_high = _vertical_span(samples, rotations[i], centres[i], halves[i])
    gaps = np.where(j_high > _top_plane_height(samples, rotations[i], centres[i], halves[i]), j_low - i_high, np.nan)
    return float(np.nanmax(gaps)) if np.any(np.isfinite(gaps)) else -np.inf


def _top_plane_height(xy: np.ndarray, rotation, centre, half) -> np.ndarray:
    """World z ``(m,)`` of the plane of the box's upward face over the points ``xy`` ``(m, 2)``."""
    axis = int(np.argmax(np.abs(rotation[2])))
    normal = rotation[:, axis] * np.sign(rotation[2, axis])
    top = centre + normal * half[axis]
    return top[2] - (np.asarray(xy, float) - top[:2]) @ normal[:2] / normal[2]


def _obb_overlap(rotation, centre, half, rotations, centres, halves) -> np.ndarray:
    """Separating-axis test of one oriented box against ``m`` others: ``(m,)`` bool, True where they overlap."""
    m = len(centres)
    overlap = np.ones(m, bool)
    for k in range(m):
        # The 15 candidate axes as rows: both boxes' face normals and the 9 cross products of their edges.
        crosses = np.cross(rotation.T[:, None, :], rotations[k].T[None, :, :]).reshape(9, 3)
        axes = np.vstack([rotation.T, rotations[k].T, crosses])
        lengths = np.linalg.norm(axes, axis=1)
        axes = axes[lengths >= 1e-9] / lengths[lengths >= 1e-9, None]
        reach = np.abs(axes @ rotation) @ half + np.abs(axes @ rotations[k]) @ halves[k]
        overlap[k] = not np.any(np.abs(axes @ (centres[k] - centre)) >= reach)
    return overlap
