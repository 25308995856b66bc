"""One box from the pieces of a top that a box lying across it splits in two (or more).

A box partly covered by a narrower box shows its top as separate pieces on either side of the box on
it. Segmentation cannot join them (they do not touch in the image) and each piece became a box of its
own: on the benchmark's noisy colour scenes these duplicates were most of the false detections. Two
detected boxes are taken for pieces of one top when

* their tops lie in one plane (normals within ``max_angle_deg``, one top's seen centre within
  ``max_offset_m`` of the other's plane: a piece's fitted normal can be a few degrees off, and over the
  tens of centimetres between two pieces that alone moves the other piece out of its plane) and their
  sides are parallel (``max_yaw_deg``, modulo 90 degrees);
* their tops have the same colour (mean RGB within ``max_colour_distance``; a cue, not a rule about our
  boxes' looks: pieces of one face are lit alike, and the uniform cardboard look passes it trivially);
* where the pieces touch, the pixels between them have their colour (the split came from the depth
  alone: noise made a depth or crease edge across one top; two touching boxes show a seam, the
  cardboard look's dark edge band or two colours); and
* the camera sees nothing but something higher in the rectangle that spans both pieces where neither
  piece is: at most ``max_contradicting_fraction`` of the samples of that gap show the plane itself or
  anything below it. Samples in the plane with the pieces' colour are more of the same top (a sliver
  segmentation left out), and samples without depth (a sensor's shadow beside the box on top) are left
  out unless they are most of the gap. Two boxes of one height side by side fail this on the crack or
  the floor between them; a top hidden under a box does not.

The merged box takes the axes and height of the piece with more pixels (or the height of whichever
piece saw its own down to the support), spans both pieces, and stays flagged ``occluded``. Geometry in
world metres.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np

from .cuboid_fit import Cuboid


@dataclass(frozen=True)
class SplitTopConfig:
    """When two detected tops are pieces of one; lengths in metres."""

    max_angle_deg: float = 12.0
    """The tops' normals differ by less than this (the normal of a narrow strip is not precise) ..."""
    max_offset_m: float = 0.006
    """... one top's seen centre lies within this of the other top's plane ..."""
    max_yaw_deg: float = 8.0
    """... and their sides are parallel to within this (modulo 90 degrees)."""
    max_colour_distance: float = 40.0
    """Mean RGB colours (0-255) of the two tops at most this far apart (Euclidean)."""
    occluder_margin_m: float = 0.01
    """A gap sample is covered when the camera sees a surface at least this much in front of the plane."""
    max_contradicting_fraction: float = 0.05
    """At most this fraction of the gap's samples with depth may show the plane or something behind it."""
    max_missing_fraction: float = 0.5
    """At most this fraction of the gap's samples may have no depth (shadows beside the box on top)."""
    inset_m: float = 0.01
    """The gap is sampled this far inside the spanning rectangle, whose sides come from two fits."""
    edge_band_px: int = 5
    """Samples this close to a piece in the image count as the piece (its outline stops short of the
    occluder's edge, where the depth is neither the plane's nor the occluder's)."""
    max_seam_fraction: float = 0.1
    """Two pieces that touch are one top when at most this fraction of the pixels between them differs
    from their colour by more than ``max_colour_distance``."""
    samples_per_side: int = 24
    """The spanning rectangle is sampled on a grid of this many points a side."""
    side_match_m: float = 0.01
    """A piece's side this close to a side of the merged rectangle is that side (for open or closed)."""


def merge_split_tops(boxes: list[Cuboid], labels: np.ndarray, face_pixels: list[np.ndarray], depth: np.ndarray,
                     color: np.ndarray, K: np.ndarray, camera_T_world: np.ndarray,
                     config: SplitTopConfig = SplitTopConfig()) -> list[Cuboid]:
    """``boxes`` with every set of split top pieces replaced by one box.

    ``labels`` ``(H, W)`` int32: the face of each pixel (face k is label k + 1, as ``Cuboid.faces`` counts);
    ``face_pixels[k]``: flat pixel indices of face k; ``depth`` ``(H, W)`` m; ``color`` ``(H, W, 3)`` RGB;
    ``K`` intrinsics; ``camera_T_world`` ``(4, 4)``.
    """
    counts = np.array([len(index) for index in face_pixels])
    flat_colour = color.reshape(-1, 3)
    mean_colour = {box.faces[0]: flat_colour[face_pixels[box.faces[0]]].mean(axis=0) for box in boxes}
    boxes = list(boxes)
    tops = [{box.faces[0]} for box in boxes]  # the faces each box's top is made of
    merged_any = True
    while merged_any:
        merged_any = False
        for i, j in ((i, j) for i in range(len(boxes)) for j in range(i + 1, len(boxes))):
            if not _alike(boxes[i], boxes[j], counts, mean_colour, config):
                continue
            # A third piece of the same top lies in the gap between two; it is seen, not contradicting.
            seen = tops[i] | tops[j] | {face for k, box in enumerate(boxes) if k not in (i, j)
                                        and _alike(box, boxes[i], counts, mean_colour, config) for face in tops[k]}
            merged = _merged(boxes[i], boxes[j], counts, mean_colour, seen, labels, depth, color, K, camera_T_world,
                             config)
            if merged is not None:
                boxes[i], tops[i] = merged, tops[i] | tops[j]
                del boxes[j], tops[j]
                merged_any = True
                break
    return boxes


def _top_centre(box: Cuboid) -> np.ndarray:
    return box.world_T_box[:3, 3] + box.world_T_box[:3, 2] * box.size[2] / 2


def _alike(a: Cuboid, b: Cuboid, counts: np.ndarray, mean_colour: np.ndarray, config: SplitTopConfig) -> bool:
    """The cheap tests: one plane, parallel sides, one colour. The normal and the sides are those of the
    piece with more pixels (a narrow strip's own normal and yaw are a few degrees off); the offset is
    taken from whichever piece's plane the other's centre lies closer to (a larger piece's can be off too)."""
    main, other = (a, b) if counts[a.faces[0]] >= counts[b.faces[0]] else (b, a)
    normal = main.world_T_box[:3, 2]
    if float(normal @ other.world_T_box[:3, 2]) < np.cos(np.radians(config.max_angle_deg)):
        return False
    step = other.seen_top_centre - main.seen_top_centre
    if min(abs(float(normal @ step)), abs(float(other.world_T_box[:3, 2] @ step))) > config.max_offset_m:
        return False
    x = main.world_T_box[:3, 0]
    parallel = max(abs(float(x @ other.world_T_box[:3, 0])), abs(float(x @ other.world_T_box[:3, 1])))
    if parallel < np.cos(np.radians(config.max_yaw_deg)):
        return False
    colour_gap = np.linalg.norm(mean_colour[a.faces[0]] - mean_colour[b.faces[0]])
    return bool(colour_gap <= config.max_colour_distance)


def _corners_in(box: Cuboid, axes: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """(4, 2) corners of the box's top in the frame ``axes`` ``(2, 3)`` at ``origin`` ``(3,)``."""
    half = box.size[:2] / 2
    corners = np.array([[sx * half[0], sy * half[1]] for sx in (-1, 1) for sy in (-1, 1)])
    world = _top_centre(box) + corners @ box.world_T_box[:3, :2].T
    return (world - origin) @ axes.T


def _gap(main: Cuboid, lo: np.ndarray, hi: np.ndarray, tops: set[int], colour: np.ndarray, labels, depth, color, K,
         camera_T_world, config: SplitTopConfig) -> str:
    """What the spanning rectangle ``[lo, hi]`` (main's top frame) shows where the faces ``tops`` are not:
    'none' (they fill it), 'covered' (only something higher, or more of the same top: in its plane and
    of its ``colour``, a sliver segmentation left out) or 'contradicting'."""
    n = config.samples_per_side
    lo, hi = lo + config.inset_m, hi - config.inset_m
    fractions = (np.arange(n) + 0.5) / n
    u, v = np.meshgrid(lo[0] + fractions * (hi[0] - lo[0]), lo[1] + fractions * (hi[1] - lo[1]), indexing="ij")
    world = _top_centre(main) + np.column_stack([u.ravel(), v.ravel()]) @ main.world_T_box[:3, :2].T
    camera = world @ camera_T_world[:3, :3].T + camera_T_world[:3, 3]
    height, width = labels.shape
    col = np.rint(K[0, 0] * camera[:, 0] / camera[:, 2] + K[0, 2]).astype(int)
    row = np.rint(K[1, 1] * camera[:, 1] / camera[:, 2] + K[1, 2]).astype(int)
    inside = (col >= 0) & (col < width) & (row >= 0) & (row < height)
    if not inside.all():
        return "contradicting"
    band = config.edge_band_px
    r0, c0 = max(row.min() - band, 0), max(col.min() - band, 0)
    window = labels[r0:row.max() + band + 1, c0:col.max() + band + 1]
    pieces = cv2.dilate(np.isin(window, np.array(sorted(tops)) + 1).astype(np.uint8),
                        np.ones((2 * band + 1, 2 * band + 1), np.uint8))
    measured = depth[row, col]
    known = np.isfinite(measured)
    covered = known & (measured < camera[:, 2] - config.occluder_margin_m)
    same_top = (known & (np.abs(measured - camera[:, 2]) <= config.max_offset_m)
                & (np.linalg.norm(color[row, col] - colour, axis=1) <= config.max_colour_distance))
    gap = ~(pieces[row - r0, col - c0] > 0) & ~same_top
    if not (gap & known).any():
        return "none"
    contradicting = np.sum(gap & known & ~covered) / np.sum(gap & known)
    if contradicting <= config.max_contradicting_fraction and np.mean(~known[gap]) <= config.max_missing_fraction:
        return "covered"
    return "contradicting"


def _seam_shows(face_a: int, face_b: int, colour: np.ndarray, labels: np.ndarray, color: np.ndarray,
                config: SplitTopConfig) -> bool:
    """Whether two touching faces are separated by a seam: the pixels between them (within
    ``edge_band_px`` of both, on neither) are not of the faces' ``colour``. True when no pixel lies
    between them (nothing says they are one)."""
    band = np.ones((2 * config.edge_band_px + 1,) * 2, np.uint8)
    rows, cols = np.nonzero((labels == face_a + 1) | (labels == face_b + 1))
    pad = 2 * config.edge_band_px
    r0, c0 = max(rows.min() - pad, 0), max(cols.min() - pad, 0)
    r1, c1 = rows.max() + pad + 1, cols.max() + pad + 1
    window = labels[r0:r1, c0:c1]
    on_a, on_b = (window == face_a + 1).astype(np.uint8), (window == face_b + 1).astype(np.uint8)
    between = (cv2.dilate(on_a, band) & cv2.dilate(on_b, band) & (1 - (on_a | on_b))) > 0
    # Only where the pieces are on both sides: at the ends the seam reaches whatever lies around them.
    between &= cv2.erode(cv2.dilate(on_a | on_b, band), np.ones((4 * config.edge_band_px + 1,) * 2, np.uint8)) > 0
    if not between.any():
        return True
    distance = np.linalg.norm(color[r0:r1, c0:c1][between].astype(float) - colour, axis=1)
    return bool(np.mean(distance > config.max_colour_distance) > config.max_seam_fraction)


def _merged(a: Cuboid, b: Cuboid, counts, mean_colour, tops: set[int], labels, depth, color, K, camera_T_world,
            config: SplitTopConfig) -> Cuboid | None:
    """The box spanning two alike pieces, or None when they are not pieces of one top (``tops``: the
    faces of every piece of it)."""
    if a.truncated or b.truncated:
        return None
    main, other = (a, b) if counts[a.faces[0]] >= counts[b.faces[0]] else (b, a)
    axes = main.world_T_box[:3, :2].T
    origin = _top_centre(main)
    corners = np.concatenate([_corners_in(main, axes, origin), _corners_in(other, axes, origin)])
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    colour = mean_colour[main.faces[0]]
    gap = _gap(main, lo, hi, tops, colour, labels, depth, color, K, camera_T_world, config)
    if gap == "contradicting" or (gap == "none" and _seam_shows(a.faces[0], b.faces[0], colour, labels, color,
                                                                 config)):
        return None
    open_sides = np.ones((2, 2), bool)
    for piece in (main, other):
        piece_lo, piece_hi = (f(_corners_in(piece, axes, origin), axis=0) for f in (np.min, np.max))
        closed = ~_open_sides_in(piece, axes)
        for axis in range(2):
            for side, (bound, piece_bound) in enumerate(((lo, piece_lo), (hi, piece_hi))):
                if abs(bound[axis] - piece_bound[axis]) < config.side_match_m and closed[axis, side]:
                    open_sides[axis, side] = False
    seen_height = [box for box in (main, other) if not box.uncertain[2]]
    height = (seen_height[0] if seen_height else main).size[2]
    extents, centre_xy = hi - lo, (lo + hi) / 2
    x, y, z = main.world_T_box[:3, 0], main.world_T_box[:3, 1], main.world_T_box[:3, 2]
    top = origin + centre_xy[0] * x + centre_xy[1] * y
    if extents[1] > extents[0]:  # X along the longer side, as fit_cuboid has it
        x, y, extents = y, -x, extents[::-1]
        open_sides = np.array([open_sides[1], open_sides[0][::-1]])
    world_T_box = np.eye(4)
    world_T_box[:3, :3] = np.column_stack([x, y, z])
    world_T_box[:3, 3] = top - z * height / 2
    uncertain = np.array([open_sides[0].any(), open_sides[1].any(), bool(main.uncertain[2] and other.uncertain[2])])
    return dataclasses.replace(main, world_T_box=world_T_box, size=np.array([extents[0], extents[1], height]),
                               uncertain=uncertain, occluded=True, open_sides=open_sides, seen_top_centre=top,
                               faces=main.faces + other.faces)


def _open_sides_in(piece: Cuboid, axes: np.ndarray) -> np.ndarray:
    """(2, 2) the piece's open sides expressed along ``axes`` ``(2, 3)`` (axis, side -/+)."""
    out = np.ones((2, 2), bool)
    for axis in range(2):
        dots = piece.world_T_box[:3, :2].T @ axes[axis]
        own = int(np.argmax(np.abs(dots)))
        sides = piece.open_sides[own]
        out[axis] = sides if dots[own] > 0 else sides[::-1]
    return out
