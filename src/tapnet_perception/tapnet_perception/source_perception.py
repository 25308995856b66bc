"""Every visible box of the source area, from one RGBD frame: size, 6D pose, and what was not seen.

The pipeline (paper sec. 3.1, "workspace state analysis"), geometry first:
back-project the depth to world points, estimate normals on a smoothed copy, segment planar faces
(``face_segmentation``), fit each face with a rectangle and test its sides (``face_rectangle``), group
faces into boxes and fit a cuboid to each group (``cuboid_fit``), join the pieces of a top that a box
lying across it splits (``split_tops``), then complete the extents that no single box shows from the
other boxes of the frame (``hidden_extents``). The depth is smoothed first
(``point_cloud.denoise_depth``) so that the same thresholds hold for a noisy sensor. Nothing here
knows how the boxes look, how large they are or how many there are; the only scene knowledge is the
support plane's height.

Faces that are not box faces are dropped by shape alone: curved or rough surfaces (plane fit residual
above ``max_face_rms_m``), outlines far from a rectangle (``min_top_fill``), and boxes thinner than
``min_box_extent_m`` (the tops of thin walls, slivers).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from .cuboid_fit import Cuboid, CuboidConfig, fit_cuboid, group_faces
from .face_rectangle import measure_face
from .face_segmentation import SegmentationConfig, opened, outline, pixels_by_label, segment_faces, touching_pairs
from .hidden_extents import HiddenExtentConfig, complete_hidden_extents
from .point_cloud import backproject, denoise_depth, estimate_normals, smooth_points
from .rgbd import BadInput, RgbdFrame, checked
from .split_tops import SplitTopConfig, merge_split_tops


@dataclass(frozen=True)
class SourcePerceptionConfig:
    """All thresholds of source-box perception."""

    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    """Face segmentation."""
    cuboid: CuboidConfig = field(default_factory=CuboidConfig)
    """Face grouping and cuboid fitting."""
    split_tops: SplitTopConfig = field(default_factory=SplitTopConfig)
    """Pieces of one top, split by a box lying across it, joined into one box."""
    hidden: HiddenExtentConfig = field(default_factory=HiddenExtentConfig)
    """Hidden extents completed from the other boxes of the frame."""
    denoise_diameter_px: int = 7
    """Depth is first smoothed by a bilateral filter of this diameter (``point_cloud.denoise_depth``) ..."""
    denoise_sigma_m: float = 0.015
    """... that keeps steps of more than a few times this depth difference (m). At the source camera's
    1.7 m a structured-light sensor's noise is about 5 mm; the filter brings it to about 2 mm, below the
    segmentation's depth thresholds, which were made for a sensor at 1 m."""
    min_box_extent_m: float = 0.02
    """Boxes with any seen extent below this are not boxes the cell handles (wall tops, slivers) (m)."""
    max_face_rms_m: float = 0.003
    """Faces less flat than this (RMS distance from their plane) are not box faces (m)."""
    ledge_width_m: float = 0.03
    """A top narrower than this that touches a wider top and nearly continues its plane (``ledge_angle_deg``,
    ``ledge_offset_m``) is a rim beside that box, not a box: the blend of a box's edge with the source-area
    wall's top next to it, or a sliver of the same top cut off by depth noise. (A partly covered box's
    visible strip lies a box's thickness below the box on it and stays.)"""
    ledge_angle_deg: float = 20.0
    """See ``ledge_width_m``."""
    ledge_offset_m: float = 0.01
    """See ``ledge_width_m``."""
    min_top_fill: float = 0.6
    """A top must cover at least this fraction of its rectangle (occluded tops still do)."""
    surroundings_px: int = 30
    """The support under a box is looked for in its image bounding box grown by this many pixels."""
    face_gap_px: int = 3
    """Faces closer than this in the image touch, for grouping."""
    border_px: int = 8
    """A top with pixels this close to the image border is cut by it (``truncated``); faces stop a few
    pixels short of the border, where normals are undefined."""


@dataclass(frozen=True)
class SourcePerception:
    """What perception saw in one source frame."""

    status: str
    """'ok'; 'partial_view' when some box is cut by the image border; 'no_boxes'; or 'bad_input: <why>'."""
    boxes: list[Cuboid]
    """The detected boxes, most upward-facing first is not implied: order is by image position."""
    face_labels: np.ndarray | None = None
    """(H, W) int32 face of each pixel (0 none), for inspection; None for bad input."""

    @property
    def refused(self) -> bool:
        """The frame was bad input: it says nothing about the scene, not even that it is empty."""
        return self.status.startswith("bad_input")


def perceive_source(frame: RgbdFrame, config: SourcePerceptionConfig = SourcePerceptionConfig()) -> SourcePerception:
    """Detect and measure the boxes of ``frame``; never raises on bad input, it reports it in ``status``."""
    try:
        frame = checked(frame)
    except BadInput as error:
        return SourcePerception(status=f"bad_input: {error}", boxes=[])
    frame = dataclasses.replace(frame, depth=denoise_depth(frame.depth, config.denoise_diameter_px,
                                                           config.denoise_sigma_m))
    camera_position = frame.world_T_camera[:3, 3]
    camera_T_world = np.linalg.inv(frame.world_T_camera)
    seg = config.segmentation
    points = backproject(frame.depth, frame.K, frame.world_T_camera)
    smooth = smooth_points(points, seg.smooth_radius_px)[::seg.normal_stride_px, ::seg.normal_stride_px]
    normals = estimate_normals(np.ascontiguousarray(smooth), seg.normal_step, camera_position)
    labels, planes = segment_faces(points, frame.depth, normals, frame.color, frame.support_z, camera_position, seg)
    if not planes:
        return SourcePerception(status="no_boxes", boxes=[], face_labels=labels)
    flat = points.reshape(-1, 3)
    pixels = pixels_by_label(labels)
    face_points = [flat[index] for index in pixels]
    rectangles = [measure_face(flat[edge], len(index), plane, frame.depth, frame.K, camera_T_world)
                  for index, edge, plane in zip(pixels, _outlines(labels), planes)]
    box_face = np.array([plane.rms <= config.max_face_rms_m for plane in planes])
    pairs = touching_pairs(labels, config.face_gap_px) - 1
    pairs = pairs[box_face[pairs].all(axis=1)] if len(pairs) else pairs
    boxes = []
    for group in group_faces(planes, pairs, config.cuboid):
        if not box_face[group].all():
            continue
        surroundings = _surroundings(group, pixels, labels, points, config.surroundings_px)
        cuboid = fit_cuboid(group, rectangles, face_points, surroundings, frame.support_z, config.cuboid)
        if cuboid is None or rectangles[cuboid.faces[0]].fill < config.min_top_fill:
            continue
        if cuboid.size.min() < config.min_box_extent_m:
            continue
        if not cuboid.truncated and _on_border(pixels[cuboid.faces[0]], labels.shape, config.border_px):
            # The top runs off the image: its extents across the border are lower bounds only.
            cuboid = dataclasses.replace(cuboid, truncated=True, uncertain=cuboid.uncertain | [True, True, False])
        boxes.append(cuboid)
    if not boxes:
        return SourcePerception(status="no_boxes", boxes=[], face_labels=labels)
    boxes = merge_split_tops(boxes, labels, pixels, frame.depth, frame.color, frame.K, camera_T_world, config.split_tops)
    boxes = [box for box in boxes if not _is_ledge(box, boxes, pairs, planes, config)]
    boxes = complete_hidden_extents(boxes, camera_position, config.hidden)
    status = "partial_view" if any(box.truncated for box in boxes) else "ok"
    return SourcePerception(status=status, boxes=boxes, face_labels=labels)


def over_area(boxes: list, min_xy, max_xy) -> list:
    """The detected ``boxes`` (``Cuboid``) centred over the rectangle ``min_xy``..``max_xy`` (world x, y).

    A camera above the source also sees what lies around it: in the cell, the container's contents and
    boxes that fell onto the table. None of those is the source's to pick, so the cell keeps its region of
    interest; ``perceive_source`` itself knows no region (it runs on any frame).
    """
    lo, hi = np.asarray(min_xy, float), np.asarray(max_xy, float)
    return [b for b in boxes if np.all(b.world_T_box[:2, 3] >= lo) and np.all(b.world_T_box[:2, 3] <= hi)]


def _is_ledge(box, boxes, pairs: np.ndarray, planes, config: SourcePerceptionConfig) -> bool:
    """Whether ``box`` is a narrow rim continuing the top of a wider box it touches (config's ``ledge_*``)."""
    if box.size[:2].min() >= config.ledge_width_m:
        return False
    face = box.faces[0]
    wider_tops = {other.faces[0] for other in boxes if other.size[:2].min() >= config.ledge_width_m}
    cos_max = np.cos(np.radians(config.ledge_angle_deg))
    for a, b in pairs:
        other = b if a == face else a if b == face else None
        if other is None or other not in wider_tops:
            continue
        plane, own = planes[other], planes[face]
        if float(plane.normal @ own.normal) > cos_max and abs(plane.distance(own.centroid)) < config.ledge_offset_m:
            return True
    return False


def _on_border(index: np.ndarray, shape: tuple[int, int], border_px: int) -> bool:
    """Whether any of the flat pixel indices lies within ``border_px`` of the image border."""
    rows, cols = index // shape[1], index % shape[1]
    return bool((rows.min() < border_px) | (cols.min() < border_px) | (rows.max() >= shape[0] - border_px)
                | (cols.max() >= shape[1] - border_px))


def _outlines(labels: np.ndarray) -> list[np.ndarray]:
    """Flat pixel indices of each face's outline after opening; a face the opening erases keeps its own."""
    outlines = pixels_by_label(outline(opened(labels)))
    raw = pixels_by_label(outline(labels))
    return [o if len(o) >= 4 else r for o, r in zip(outlines + [[]] * (len(raw) - len(outlines)), raw)]


def _surroundings(group, pixels, labels, points, margin_px) -> np.ndarray:
    """``(m, 3)`` valid world points in the group's image bounding box grown by ``margin_px``, not on it."""
    height, width = labels.shape
    index = np.concatenate([pixels[k] for k in group])
    rows, cols = index // width, index % width
    r0, r1 = max(rows.min() - margin_px, 0), min(rows.max() + margin_px + 1, height)
    c0, c1 = max(cols.min() - margin_px, 0), min(cols.max() + margin_px + 1, width)
    window = points[r0:r1:2, c0:c1:2].reshape(-1, 3)  # every other pixel: the support needs no more
    in_group = np.zeros(labels.max() + 1, bool)
    in_group[np.asarray(group) + 1] = True
    own = in_group[labels[r0:r1:2, c0:c1:2].ravel()]
    return window[~own & np.isfinite(window[:, 0])]
