"""Hidden extents of the boxes of one frame, estimated from each other (paper sec. 3.1, cuboid fitting).

``fit_cuboid`` sees one box at a time: its top, and around it whatever the camera sees. Two things it
cannot know are settled here from the other boxes of the same frame, because in a pile the thing that
hides a box is usually another box that was found too:

1. *A top partly under another box.* A side of the top that ends at an occluder (``open_sides``, not the
   image border) is moved to the higher boxes the camera sees just beyond it (the line of sight past
   the side crosses their top): to the occluder's near side, and when the occluder's estimated bottom
   is at this top (it rests on this box), ``under_occluder_fraction`` of the way on to its far side.
   Without it the box would not reach under the box lying on it at all, and the Movement Block between
   them would be lost. A taller box standing beside the top hides its side just as well; the
   occluder's own bottom is what tells the two apart, and only as well as that estimate goes.
2. *The bottom of a box standing on other boxes.* When the height was not seen (no side face down to the
   support), the box rests on the highest lower top whose footprint overlaps its own by at least
   ``min_support_overlap_m2`` and ``min_support_fraction`` of it, at least ``min_height_m`` below its top
   (after step 1, so that a box hidden under this one counts with the part
   of it that is hidden). Without such a box the estimate of ``fit_cuboid`` (surroundings or support
   plane) stays.

Both kinds of extent stay flagged ``uncertain``. Geometry in world metres; footprints are the top-view
projections of the tops' rectangles.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np

from .cuboid_fit import Cuboid

_SQUARE = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
_EDGE_SAMPLES = 9  # points along an open side whose view is tested for an occluder


@dataclass(frozen=True)
class HiddenExtentConfig:
    """Rules of hidden-extent completion; lengths in metres."""

    occluder_gap_m: float = 0.01
    """A higher box whose top the camera sees this close beyond an open side of a top is what hides it."""
    under_occluder_fraction: float = 0.3
    """An occluded side first reaches the occluder's near side: the strip between is the perspective
    shadow of the higher top. When the occluder's own estimated bottom is at this top (it rests on this
    box) the side goes on this fraction of the way to the occluder's far side; when the occluder stands
    lower (beside this box, on the table or another box) it stops there. On development piles (seeds
    5000-5059, colour) precedence F1 was 0.779 with the former rule (0.15 of the way under every
    occluder found within 1 cm in top view), 0.825 / 0.828 / 0.821 with 0.5 / 0.3 / 0.7 of the way
    under resting occluders only, and 0.819 with the full way."""
    level_tolerance_m: float = 0.006
    """Tops less than this below a box's top are at its level: beside it, not under it."""
    min_support_overlap_m2: float = 4e-4
    """Footprints must overlap this much (2 cm x 2 cm) for one box to rest on the other."""
    min_support_fraction: float = 0.4
    """... and that overlap must cover this fraction of the box's own footprint. A lower neighbour beside
    the box, its hidden side moved a little under it (step 1), overlaps it in a sliver along one side;
    taking such a neighbour for the support was the commonest wrong height (on development seeds
    5000-5024, colour look: precedence F1 0.68 with any 2 cm x 2 cm overlap, 0.76 with 40 %, 0.76 without
    step 2 at all)."""
    min_height_m: float = 0.02
    """A top less than this below a box's top is not what it rests on: no box the cell handles is that
    thin (``CuboidConfig.min_height_m``); it is a lower neighbour whose hidden side reached under it."""


def complete_hidden_extents(boxes: list[Cuboid], camera_position,
                            config: HiddenExtentConfig = HiddenExtentConfig()) -> list[Cuboid]:
    """``boxes`` with occluded sides extended and unseen bottoms put on the boxes under them.

    ``camera_position``: ``(3,)`` world position of the camera that saw them (m).
    """
    camera_position = np.asarray(camera_position, float)
    boxes = [_extend_under_occluders(i, boxes, camera_position, config) for i in range(len(boxes))]
    return [_rest_on_boxes_below(i, boxes, config) for i in range(len(boxes))]


def _top_centre(box: Cuboid) -> np.ndarray:
    return box.world_T_box[:3, 3] + box.world_T_box[:3, 2] * box.size[2] / 2


def _footprint(box: Cuboid) -> np.ndarray:
    """(4, 2) float32 top-view corners of the box's top rectangle."""
    axes = box.world_T_box[:3, :2]
    corners = _top_centre(box) + (_SQUARE * box.size[:2] / 2) @ axes.T
    return corners[:, :2].astype(np.float32)


def _top_height_at(box: Cuboid, xy: np.ndarray) -> float:
    """World height of the box's top plane over the point ``xy`` (m)."""
    normal, centre = box.world_T_box[:3, 2], _top_centre(box)
    return float(centre[2] - (normal[:2] @ (xy - centre[:2])) / max(normal[2], 1e-6))


def _extend_under_occluders(i: int, boxes: list[Cuboid], camera_position: np.ndarray,
                            config: HiddenExtentConfig) -> Cuboid:
    """Box i with each open, unclipped side of its top moved under the higher boxes that hide it."""
    box = boxes[i]
    if box.truncated or not box.open_sides.any():
        return box
    size, world_T_box = box.size.copy(), box.world_T_box.copy()
    top = _top_centre(box)
    for axis, side in zip(*np.nonzero(box.open_sides)):
        direction = world_T_box[:3, axis] * (2 * side - 1)
        across = world_T_box[:3, 1 - axis] * box.size[1 - axis] / 2
        edge = top + direction * box.size[axis] / 2
        beyond = edge + direction * config.occluder_gap_m + np.linspace(-1, 1, _EDGE_SAMPLES)[:, None] * across
        grow = 0.0
        for k, other in enumerate(boxes):
            if k == i or _top_centre(other)[2] <= top[2] + config.level_tolerance_m:
                continue
            if not _hides(other, beyond, camera_position, config.occluder_gap_m):
                continue
            along = (_footprint(other) - edge[:2]) @ direction[:2]
            near, far = max(float(along.min()), 0.0), max(float(along.max()), 0.0)
            bottom = _top_centre(other)[2] - other.size[2] * other.world_T_box[2, 2]
            rests = abs(bottom - top[2]) <= config.level_tolerance_m
            grow = max(grow, near + (config.under_occluder_fraction * (far - near) if rests else 0.0))
        size[axis] += grow
        world_T_box[:3, 3] += direction * grow / 2
    return dataclasses.replace(box, size=size, world_T_box=world_T_box)


def _hides(box: Cuboid, points: np.ndarray, camera_position: np.ndarray, margin_m: float) -> bool:
    """Whether the camera's view of any of ``points`` ``(m, 3)`` passes through ``box``'s top.

    Each line of sight is cut at the height of the top's centre; the top's footprint is grown by
    ``margin_m`` for estimation error.
    """
    height = _top_centre(box)[2]
    scale = (camera_position[2] - height) / (camera_position[2] - points[:, 2])
    crossing = camera_position[:2] + (points[:, :2] - camera_position[:2]) * scale[:, None]
    local = (crossing - _top_centre(box)[:2]) @ box.world_T_box[:2, :2]
    return bool(np.any(np.all(np.abs(local) <= box.size[:2] / 2 + margin_m, axis=1)))


def _rest_on_boxes_below(i: int, boxes: list[Cuboid], config: HiddenExtentConfig) -> Cuboid:
    """Box i standing on the highest lower top under it, when its own height was not seen."""
    box = boxes[i]
    if not box.uncertain[2]:
        return box
    top, normal = _top_centre(box), box.world_T_box[:3, 2]
    footprint = _footprint(box)
    least = max(config.min_support_overlap_m2, config.min_support_fraction * abs(cv2.contourArea(footprint)))
    gap = None
    for k, other in enumerate(boxes):
        if k == i:
            continue
        area, overlap = cv2.intersectConvexConvex(footprint, _footprint(other))
        if area < least or overlap is None:
            continue
        xy = overlap.reshape(-1, 2).astype(float).mean(axis=0)
        below = _top_height_at(box, xy) - _top_height_at(other, xy)
        if below >= max(config.level_tolerance_m, config.min_height_m) and (gap is None or below < gap):
            gap = below
    if gap is None:
        return box
    height = gap * normal[2]  # the vertical gap, measured along the box's own Z
    world_T_box = box.world_T_box.copy()
    world_T_box[:3, 3] = top - normal * height / 2
    size = box.size.copy()
    size[2] = height
    return dataclasses.replace(box, size=size, world_T_box=world_T_box)
