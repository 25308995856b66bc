"""Planar faces of the boxes in one frame: region growing on normals and depth continuity, split by colour.

The pipeline, on the organised world cloud ``(H, W, 3)``:

1. Drop the support plane (points within ``support_margin_m`` of ``support_z``) and pixels without depth.
2. Mark edge pixels: a depth jump to a 4-neighbour, a crease (normals ``crease_offset_px`` apart on either
   side disagree by more than ``crease_angle_deg``), or a colour edge (Canny on any RGB channel).
3. The connected regions of non-edge pixels are the *segments*; each gets a least-squares plane.
4. Segments are sorted into *cores*, big and rectangular (a box face with uniform colour, or the uniform
   interior of a textured face), and *fragments* (a face's printed border band, slivers, the visible
   part of an occluded face). Touching coplanar segments are then joined: a fragment next to exactly one
   coplanar core joins it; a fragment next to several (the border bands of two touching boxes of one
   height) is shared out among them pixel by pixel; fragments next to no core join each other.
   Two cores are never joined: a colour or depth edge between two rectangles is what separates boxes
   that touch at the same height.
5. The faces then grow back over the edge bands, each pixel going to the nearest face whose plane it lies
   on, so face outlines reach the true box edges instead of stopping at the edge mask.

Returns a label image (0 = no face) and one ``Plane`` per face.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .grouping import component_roots
from .plane_fit import Plane, fit_plane


@dataclass(frozen=True)
class SegmentationConfig:
    """Thresholds of face segmentation; lengths in metres, angles in degrees, sizes in pixels."""

    support_margin_m: float = 0.004
    """Points lower than this above the support surface belong to it (twice the depth noise at 1 m)."""
    smooth_radius_px: int = 2
    """Half side of the box filter applied to the cloud before normals are taken."""
    normal_stride_px: int = 2
    """Normals are taken on every this many pixels (a coarser grid: creases need no finer one)."""
    normal_step: int = 1
    """Half baseline of the central differences that give normals, in normal-grid steps."""
    crease_offset: int = 2
    """Normals this many normal-grid steps either side of a pixel are compared to find creases."""
    crease_angle_deg: float = 20.0
    """Normals that far apart across a pixel make it a crease."""
    depth_jump_m: float = 0.008
    """A step in depth larger than this between 4-neighbours is a depth edge."""
    canny_low: int = 40
    """Canny hysteresis thresholds on each 8-bit colour channel."""
    canny_high: int = 90
    """See ``canny_low``."""
    min_segment_px: int = 30
    """Segments smaller than this are edge noise and are dropped before joining."""
    min_core_px: int = 150
    """Smallest core (uniform rectangular segment)."""
    core_fill: float = 0.85
    """A core fills at least this fraction of its minimum-area rectangle."""
    coplanar_angle_deg: float = 6.0
    """Segments whose normals differ by less than this ..."""
    coplanar_offset_m: float = 0.004
    """... and whose centroids lie within this of each other's plane are coplanar."""
    grow_tolerance_m: float = 0.004
    """An edge-band pixel joins a face when it lies within this of the face's plane."""
    grow_max_px: int = 10
    """Faces grow over edge bands at most this far."""
    min_face_px: int = 60
    """Faces smaller than this after growing are dropped."""


def segment_faces(points: np.ndarray, depth: np.ndarray, normals: np.ndarray, color: np.ndarray, support_z: float,
                  camera_position: np.ndarray, config: SegmentationConfig) -> tuple[np.ndarray, list[Plane]]:
    """Label image ``(H, W)`` int32 (0 none, k face k) and planes ``[k - 1]`` of the faces in a frame.

    ``points``: raw organised world cloud (m); ``depth``: the depth image it came from (m); ``normals``: from the smoothed cloud, on every
    ``normal_stride_px``-th pixel (``(ceil(H / s), ceil(W / s), 3)``); ``color``: RGB;
    ``camera_position``: ``(3,)`` optical centre in world (m), which orients the plane normals outward.
    """
    candidate = np.isfinite(points[..., 2]) & (points[..., 2] > support_z + config.support_margin_m)
    seeds = candidate & ~_edges(depth, normals, color, config)
    count, segments = cv2.connectedComponents(seeds.astype(np.uint8), connectivity=4)
    segments, planes, is_core = _segment_planes(segments, count, points, camera_position, config)
    faces = _join(segments, planes, is_core, points, candidate, config)
    return _grow_and_refit(faces, points, candidate, camera_position, config)


def _edges(depth, normals, color, config) -> np.ndarray:
    """``(H, W)`` bool: depth jumps, creases and colour edges."""
    edge = ~np.isfinite(depth)
    for axis in (0, 1):
        jump = ~(np.abs(np.diff(depth, axis=axis)) <= config.depth_jump_m)  # NaN neighbours count as jumps
        pad = [(0, 0), (0, 0)]
        pad[axis] = (1, 0)
        edge |= np.pad(jump, pad) | np.pad(jump, [(b, a) for a, b in pad])
    k = config.crease_offset
    cos_crease = np.cos(np.radians(config.crease_angle_deg))
    coarse = np.zeros(normals.shape[:2], bool)
    coarse[:, k:-k] |= ~(np.einsum("hwc,hwc->hw", normals[:, :-2 * k], normals[:, 2 * k:]) > cos_crease)
    coarse[k:-k] |= ~(np.einsum("hwc,hwc->hw", normals[:-2 * k], normals[2 * k:]) > cos_crease)
    stride = config.normal_stride_px
    crease = np.repeat(np.repeat(coarse, stride, axis=0), stride, axis=1)[:edge.shape[0], :edge.shape[1]]
    colour = np.zeros_like(edge)
    for channel in range(3):
        colour |= cv2.Canny(np.ascontiguousarray(color[..., channel]), config.canny_low, config.canny_high) > 0
    colour = cv2.dilate(colour.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    return edge | crease | colour


def _segment_planes(segments, count, points, camera_position, config):
    """Drop tiny segments, renumber, fit planes, tell cores from fragments."""
    sizes = np.bincount(segments.ravel(), minlength=count)
    keep = sizes >= config.min_segment_px
    keep[0] = False
    renumber = np.zeros(count, np.int32)
    renumber[keep] = np.arange(1, keep.sum() + 1)
    segments = renumber[segments]
    pixels = pixels_by_label(segments)
    boundary = pixels_by_label(outline(segments))
    planes, is_core = [], []
    for index, edge in zip(pixels, boundary):
        plane = fit_plane(points.reshape(-1, 3)[index], camera_position)
        planes.append(plane)
        is_core.append(len(index) >= config.min_core_px and _fill(len(index), edge, segments.shape[1]) >= config.core_fill)
    return segments, planes, np.array(is_core, bool)


def _fill(area_px: int, outline_index: np.ndarray, width: int) -> float:
    """Fraction of its minimum-area image rectangle that a pixel set of ``area_px`` with this outline covers."""
    uv = np.column_stack([outline_index % width, outline_index // width]).astype(np.float32)
    (_, _), (a, b), _ = cv2.minAreaRect(uv)
    return area_px / max((a + 1) * (b + 1), 1.0)


def pixels_by_label(labels: np.ndarray) -> list[np.ndarray]:
    """Flat pixel indices of each label 1..max, without one full-image mask a label.

    Only the labelled pixels are sorted: outline images are mostly 0, and so is much of a scene.
    """
    flat = labels.ravel()
    index = np.flatnonzero(flat)
    keys = flat[index].astype(np.uint16)  # stable sort of 16-bit keys is a radix sort: linear time
    by_label = np.argsort(keys, kind="stable")
    bounds = np.searchsorted(keys[by_label], np.arange(1, int(flat.max(initial=0)) + 2))
    order = index[by_label]
    return [order[bounds[i]:bounds[i + 1]] for i in range(len(bounds) - 1)]


def _coplanar(a: Plane, b: Plane, config) -> bool:
    cos_max = np.cos(np.radians(config.coplanar_angle_deg))
    return (abs(float(a.normal @ b.normal)) > cos_max and abs(a.distance(b.centroid)) < config.coplanar_offset_m
            and abs(b.distance(a.centroid)) < config.coplanar_offset_m)


def outline(labels: np.ndarray) -> np.ndarray:
    """``labels`` kept only on pixels with a 4-neighbour of another label (0 elsewhere): face outlines.

    A face's convex hull, in the image or in its plane (a projective image of it), is that of its outline.
    """
    inner = np.zeros(labels.shape, bool)
    inner[1:-1, 1:-1] = ((labels[1:-1, 1:-1] == labels[:-2, 1:-1]) & (labels[1:-1, 1:-1] == labels[2:, 1:-1])
                         & (labels[1:-1, 1:-1] == labels[1:-1, :-2]) & (labels[1:-1, 1:-1] == labels[1:-1, 2:]))
    return np.where(inner, 0, labels)


def opened(labels: np.ndarray, radius_px: int = 2) -> np.ndarray:
    """Morphological opening of every label at once with a square of side ``2 r + 1``.

    It removes spurs narrower than the square (edge-band pixels that grew to the wrong one of two
    touching faces near a corner), which would otherwise widen a face's hull; straight sides stay put.
    """
    kernel = np.ones((2 * radius_px + 1, 2 * radius_px + 1), np.uint8)
    values = labels.astype(np.float32)
    uniform = cv2.erode(values, kernel) == cv2.dilate(values, kernel)
    return cv2.dilate(np.where(uniform, values, 0).astype(np.float32), kernel).astype(labels.dtype)


def touching_pairs(labels: np.ndarray, gap_px: int = 1) -> np.ndarray:
    """``(m, 2)`` unique label pairs ``a < b`` (labels > 0) no more than ``gap_px`` apart along a row or column."""
    pairs = []
    for d in range(1, gap_px + 1):
        pairs += _pairs_at(labels, d)
    pairs = np.concatenate(pairs)
    return np.unique(pairs, axis=0) if len(pairs) else pairs.reshape(0, 2)


def _pairs_at(labels: np.ndarray, d: int) -> list[np.ndarray]:
    pairs = []
    for a, b in ((labels[:, :-d], labels[:, d:]), (labels[:-d], labels[d:])):
        meet = (a != b) & (a > 0) & (b > 0)
        pairs.append(np.column_stack([np.minimum(a[meet], b[meet]), np.maximum(a[meet], b[meet])]))
    return pairs


def _join(segments, planes, is_core, points, candidate, config) -> np.ndarray:
    """Label image of faces: segments joined by the core/fragment rules of the module docstring."""
    n = len(planes)
    touching = touching_pairs(_grow(segments, points, planes, candidate, config))
    coplanar = [(a - 1, b - 1) for a, b in touching if _coplanar(planes[a - 1], planes[b - 1], config)]
    cores_of = [[] for _ in range(n)]
    for a, b in coplanar:
        if is_core[a] != is_core[b]:
            fragment, core = (a, b) if is_core[b] else (b, a)
            cores_of[fragment].append(core)
    face_of = component_roots(n, [(a, b) for a, b in coplanar if not is_core[a] and not is_core[b]
                                  and not cores_of[a] and not cores_of[b]])
    shared = np.zeros(n, bool)
    for fragment in range(n):
        if len(cores_of[fragment]) == 1:
            face_of[fragment] = cores_of[fragment][0]
        shared[fragment] = len(cores_of[fragment]) > 1
    lookup = np.concatenate([[-1], np.where(shared, -1, face_of)])
    _, dense = np.unique(lookup, return_inverse=True)  # -1 (no face) becomes 0, faces 1..m
    return dense.astype(np.int32)[segments]


def _grow(labels, points, planes, candidate, config) -> np.ndarray:
    """Give each unlabelled candidate pixel the nearest label within ``grow_max_px`` whose plane it is on."""
    unlabelled = labels == 0
    distance, nearest_zero = cv2.distanceTransformWithLabels(
        unlabelled.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE, labelType=cv2.DIST_LABEL_PIXEL)
    labelled_values = labels[~unlabelled]  # raster order, as DIST_LABEL_PIXEL numbers the zero pixels
    todo = np.flatnonzero((unlabelled & candidate & (distance <= config.grow_max_px)).ravel())
    if not len(todo) or not len(labelled_values):
        return labels.copy()
    nearest = labelled_values[nearest_zero.ravel()[todo] - 1]
    normals = np.array([p.normal for p in planes], np.float32)
    offsets = np.array([p.offset for p in planes], np.float32)
    k = nearest - 1
    on_plane = np.abs(np.einsum("nc,nc->n", points.reshape(-1, 3)[todo], normals[k]) - offsets[k]) \
        < config.grow_tolerance_m
    grown = labels.copy().ravel()
    grown[todo[on_plane]] = nearest[on_plane]
    return grown.reshape(labels.shape)


def _grow_and_refit(faces, points, candidate, camera_position, config) -> tuple[np.ndarray, list[Plane]]:
    """Refit each face's plane, grow faces over edge bands, drop small ones, refit on the grown pixels."""
    flat = points.reshape(-1, 3)
    planes = ([fit_plane(flat[index], camera_position) for index in pixels_by_label(faces)]
              if faces.max() > 0 else [])  # refit: joined faces have new pixels
    grown = _grow(faces, points, planes, candidate, config) if planes else faces
    sizes = np.bincount(grown.ravel(), minlength=len(planes) + 1)
    keep = sizes >= config.min_face_px
    keep[0] = False
    renumber = np.zeros(len(sizes), np.int32)
    renumber[keep] = np.arange(1, keep.sum() + 1)
    grown = renumber[grown]
    planes = ([fit_plane(flat[index], camera_position) for index in pixels_by_label(grown)]
              if grown.max() > 0 else [])
    return grown, planes
