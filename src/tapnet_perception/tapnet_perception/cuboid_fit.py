"""Faces grouped into boxes, and one cuboid (size and 6D pose) fitted to each group.

Grouping: two faces belong to one box when they are perpendicular, touch in the image and meet at a
convex edge (each lies behind the other's plane). Chains of such pairs form a group.

The cuboid's frame is centred in the box with local Z along the normal of the group's most upward face,
the *top*, and X, Y along the sides of the top's rectangle (X the longer seen side). Every group point
is expressed in that frame; X and Y span the union of the faces' extents. The top is the only side whose
position is seen for sure; the bottom is found in this order:

1. a side face reaching down to the support plane: the box stands on it, height known;
2. the highest *level* in the ring just outside the footprint, a depth below the top that at least
   ``level_fraction`` of the ring shares (the top of a box it may rest on), never above what the side
   faces show nor less than ``min_height_m`` below the top; a median of the whole ring, as before, mixed the table seen past an overhang with the
   box underneath and gave heights between the two;
3. otherwise the support plane under the lowest top corner (a box standing on the table, sides hidden).

``hidden_extents`` then revises cases 2 and 3 with the other boxes of the frame. Cases 2 and 3 flag Z
``uncertain``; X or Y are flagged when a side of the top is open (cut by the image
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
    level_fraction: float = 0.25
    """A surface around a footprint is a level the box may stand on when this fraction of the ring lies on it."""
    level_min_sides: int = 2
    """A level the box stands on shows beyond at least this many sides of its footprint: a box on another
    box sees that box's top around it, a box on the table beside a narrower lower box sees the lower top
    beyond one side only. Any ring point counts for a side: a lower box wider than the side also shows
    at the corners and still passes, but asking for a share of each side lost more boxes that do rest
    on others (development seeds 5000-5024, colour: precedence F1 0.766 with any point, 0.758 with 10 %
    of a side, 0.742 with 25 %; 0.763 without the rule)."""
    min_height_m: float = 0.02
    """A level less than this below the top is not what the box stands on: no box the cell handles is that
    thin. (A box top level with the source-area wall saw the wall's top edge 15 mm below as its support,
    became a 15 mm box and was dropped as a sliver.)"""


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
    open_sides: np.ndarray
    """(2, 2) bool ``[axis, side]``: the top's side at ``-X``/``-Y`` (0) or ``+X``/``+Y`` (1) is not a seen
    edge (the border, a hole or an occluder ends the view there) and no side face closes it."""
    seen_top_centre: np.ndarray
    """(3,) centre of the rectangle fitted to the seen part of the top (m); estimates of hidden extents
    move the cuboid, not this."""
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
                  occluded=bool(rect.open_sides.any() and not rect.cut_by_border), open_sides=~closed,
                  seen_top_centre=rect.centre,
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
    axis = np.argmax(offset[ring] - half, axis=1)  # the side of the footprint each ring point lies beyond
    side = 2 * axis + (local[ring, axis] > centre[axis])
    return _highest_level(below[ring], side, side_depth, to_support, config), False


def _highest_level(below: np.ndarray, side: np.ndarray, side_depth: float, to_support: float, config) -> float:
    """Depth under the top (m) of the highest surface in the ring around a footprint, or of the support.

    ``below`` ``(m,)``: how far each ring point lies under the top; ``side`` ``(m,)`` the side of the
    footprint it lies beyond (0..3). A *level* is a depth that at least ``level_fraction`` of the ring
    shares (within ``support_tolerance_m``), with points beyond at least ``level_min_sides`` sides; the highest level that
    is not above what the side faces show nor within ``min_height_m`` of the top is taken, else the
    support plane under the lowest corner.
    """
    tol = config.support_tolerance_m
    lowest = max(side_depth - tol, config.min_height_m)
    candidates = np.sort(below[(below >= lowest) & (below < to_support - tol)])
    count = np.searchsorted(candidates, candidates + tol, side="right") - np.searchsorted(candidates, candidates - tol)
    for level in candidates[count >= config.level_fraction * len(below)]:
        if len(np.unique(side[np.abs(below - level) <= tol])) >= config.level_min_sides:
            return float(np.median(candidates[np.abs(candidates - level) <= tol]))
    return to_support
