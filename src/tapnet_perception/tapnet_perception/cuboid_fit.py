"""Faces grouped into boxes, and one cuboid (size and 6D pose) fitted to each group.

Grouping: two faces belong to one box when they are perpendicular, touch in the image and meet at a
convex edge (each lies behind the other's plane). Chains of such pairs form a group.

The cuboid's frame is centred in the box with local Z along the normal of the group's most upward face,
the *top*, and X, Y along the sides of the top's rectangle (X the longer seen side). Every group point
is expressed in that frame; X and Y span the union of the faces' extents. The top is the only side whose
position is seen for sure; the bottom is found in this order:

1. a side face reaching down to the support plane: the box stands on it, height known;
2. the support plane under the lowest top corner when the surroundings just outside the footprint
   are mostly the support plane too (a box standing on the table, its sides hidden);
3. otherwise the median depth of the surroundings just outside the footprint (the box or table it
   rests on), never less than what the side faces show.

Cases 2 and 3 flag Z ``uncertain``; X or Y are flagged when a side of the top is open (cut by the image
border, a hole or an occluder) and no side face closes it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .face_rectangle import FaceRectangle
from .grouping import component_roots
from .plane_fit import Plane


@dataclass(frozen=True)
class CuboidConfig:
    """Rules of grouping and cuboid fitting; lengths in metres."""

    perpendicular_cos: float = 0.17
    """Faces whose normals' |cos| is below this (about 80 to 100 degrees apart) may share a box."""
    min_top_normal_z: float = 0.5
    """A box's top must face up at least this much (some face of any box does, by 0.577, when visible)."""
    ring_inner_m: float = 0.004
    """The surroundings of a footprint start this far outside it ..."""
    ring_outer_m: float = 0.02
    """... and end this far outside it."""
    support_tolerance_m: float = 0.006
    """Heights within this of each other are one level (side face bottom vs support, ring vs support)."""
    support_fraction: float = 0.5
    """Case 2 of the module docstring needs at least this fraction of the surroundings on the support."""


@dataclass(frozen=True)
class Cuboid:
    """A fitted box (world frame, metres)."""

    world_T_box: np.ndarray
    """(4, 4) pose of the box centre; columns 0..2 are the local X, Y, Z axes."""
    size: np.ndarray
    """(3,) extents along local X, Y, Z (m)."""
    uncertain: np.ndarray
    """(3,) bool, extents that were estimated, not seen between two real edges."""
    truncated: bool
    """The top is cut by the image border or a hole in the depth: the box is only partly in view."""
    occluded: bool
    """Something in front hides part of the top."""
    faces: tuple[int, ...]
    """Indices of the faces (into the segmentation's list) the box was fitted to; the top first."""


def group_faces(planes: list[Plane], pairs: np.ndarray, config: CuboidConfig) -> list[list[int]]:
    """Face indices grouped into boxes; ``pairs`` ``(m, 2)`` are the 0-based faces that touch in the image."""
    joined = []
    for a, b in pairs:
        pa, pb = planes[a], planes[b]
        perpendicular = abs(float(pa.normal @ pb.normal)) < config.perpendicular_cos
        convex = pa.distance(pb.centroid) < 0 and pb.distance(pa.centroid) < 0
        if perpendicular and convex:
            joined.append((a, b))
    groups: dict[int, list[int]] = {}
    for i, root in enumerate(component_roots(len(planes), joined)):
        groups.setdefault(int(root), []).append(i)
    return list(groups.values())


def fit_cuboid(group: list[int], rectangles: list[FaceRectangle], face_points: list[np.ndarray],
               surroundings: np.ndarray, support_z: float, config: CuboidConfig) -> Cuboid | None:
    """The cuboid of one face group, or None when the group shows no top.

    ``face_points[k]``: ``(n_k, 3)`` world points of face k; ``surroundings``: ``(m, 3)`` world points near
    the group in the image that belong to no face of it (for the support estimate).
    """
    top = max(group, key=lambda k: rectangles[k].normal[2])
    rect = rectangles[top]
    if rect.normal[2] < config.min_top_normal_z:
        return None
    open_sides = rect.open_sides
    if rect.extents[1] > rect.extents[0]:  # X along the longer side: X = old Y, Y = -old X
        axes = np.stack([rect.axes[1], -rect.axes[0], rect.normal])
        extents = rect.extents[::-1]
        open_xy = np.array([open_sides[1], open_sides[0][::-1]])
    else:
        axes = np.stack([rect.axes[0], rect.axes[1], rect.normal])
        extents = rect.extents
        open_xy = open_sides.copy()
    top_height = float(rect.centre @ rect.normal)
    lo = np.zeros(3)
    hi = np.zeros(3)
    half = extents / 2
    centre_xy = np.array([rect.centre @ axes[0], rect.centre @ axes[1]])
    lo[:2], hi[:2] = centre_xy - half, centre_xy + half
    lo[2] = hi[2] = top_height
    closed = ~open_xy
    side_depth = 0.0
    for k in group:
        if k == top:
            continue
        local = face_points[k] @ axes.T
        f_lo, f_hi = np.quantile(local, [0.002, 0.998], axis=0)
        side_axis = int(np.argmax(np.abs(axes[:2] @ rectangles[k].normal)))
        along = 1 - side_axis  # the horizontal extent a side face shows
        lo[along], hi[along] = min(lo[along], f_lo[along]), max(hi[along], f_hi[along])
        closed[along] |= ~rectangles[k].open_sides.any()
        side_depth = max(side_depth, top_height - float(f_lo[2]))
    height, z_certain = _height(rect, axes, lo, hi, top_height, side_depth, surroundings, support_z, config)
    size = np.array([hi[0] - lo[0], hi[1] - lo[1], height])
    centre_local = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, top_height - height / 2])
    world_T_box = np.eye(4)
    world_T_box[:3, :3] = axes.T
    world_T_box[:3, 3] = axes.T @ centre_local
    uncertain = np.array([not closed[0].all(), not closed[1].all(), not z_certain])
    return Cuboid(world_T_box=world_T_box, size=size, uncertain=uncertain, truncated=rect.cut_by_border,
                  occluded=bool(rect.open_sides.any() and not rect.cut_by_border),
                  faces=(top, *[k for k in group if k != top]))


def _height(rect, axes, lo, hi, top_height, side_depth, surroundings, support_z, config) -> tuple[float, bool]:
    """Height of the box below its top (m) and whether it was seen (case 1) or estimated."""
    corners = np.array([[x, y] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])]) @ axes[:2]
    corners_world = corners + top_height * axes[2]
    to_support = float(np.min((corners_world[:, 2] - support_z) / max(axes[2, 2], 1e-6)))
    if side_depth >= to_support - config.support_tolerance_m:
        return to_support, True
    local = surroundings @ axes.T
    centre = (lo[:2] + hi[:2]) / 2
    half = (hi[:2] - lo[:2]) / 2
    offset = np.abs(local[:, :2] - centre)
    below = top_height - local[:, 2]
    ring = (np.all(offset < half + config.ring_outer_m, axis=1) & ~np.all(offset < half + config.ring_inner_m, axis=1)
            & (below > config.support_tolerance_m))
    if not ring.any():
        return max(side_depth, to_support), False
    on_support = np.mean(np.abs(surroundings[ring, 2] - support_z) < config.support_tolerance_m)
    if on_support >= config.support_fraction:
        return to_support, False
    return float(np.clip(max(np.median(below[ring]), side_depth), 0.0, to_support)), False

