"""Rectangle fit of one planar face, and whether each of its four sides is a real box edge.

A face's points are projected into its plane and fitted with the minimum-area rectangle
(``cv2.minAreaRect``, 0.2 mm median error on fully visible tops in our measurements). The outline of the
visible pixels stops where the box ends *or* where the view of it ends: the image border, a hole in
the depth, or something in front. Each side is checked by looking just beyond it: a point a few pixels
outside the rectangle, in the face's plane, is projected into the image; if the depth measured there is
farther than the point, the camera sees past the box there and the side is a real edge. Otherwise the
side is *open* and the extent across it is only a lower bound.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .plane_fit import Plane

PROBE_OFFSET_PX = 3.0
"""How far outside a side, in pixels at the face's depth, the edge test looks."""
PROBE_TOLERANCE_M = 0.004
"""A measured depth nearer than the probe by more than this means something is in front of the side."""
OPEN_FRACTION = 0.2
"""A side is open when more than this fraction of its probes do not see past the box."""


@dataclass(frozen=True)
class FaceRectangle:
    """A rectangle in a face's plane (world frame, metres)."""

    centre: np.ndarray
    """(3,) centre of the rectangle, on the plane."""
    axes: np.ndarray
    """(2, 3) unit in-plane directions of the two sides; ``cross(axes[0], axes[1]) = normal``."""
    extents: np.ndarray
    """(2,) side lengths along ``axes`` (m)."""
    normal: np.ndarray
    """(3,) outward unit normal of the face."""
    open_sides: np.ndarray
    """(2, 2) bool, ``[axis, side]``: the side at ``-axes[a]`` (0) or ``+axes[a]`` (1) is not a seen edge."""
    cut_by_border: bool
    """Some side runs into the image border or a hole (depth missing), not just an occluder."""
    fill: float
    """Fraction of the rectangle covered by the face's pixels at the face's pixel density."""


def plane_basis(normal: np.ndarray) -> np.ndarray:
    """(2, 3) orthonormal in-plane axes ``e1, e2`` with ``cross(e1, e2) = normal``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(helper, normal)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(normal, e1)])


def fit_rectangle(outline_points: np.ndarray, area_px: int, plane: Plane,
                  pixel_size_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Minimum-area rectangle of a face: ``(centre (3,), axes (2, 3), extents (2,), fill)``.

    ``outline_points``: ``(n, 3)`` world points of the face's outline pixels (its hull is theirs);
    ``area_px``: the face's pixel count.
    ``pixel_size_m`` is the footprint of one pixel on the face; the outline of pixel centres falls short of
    the true edge by half a pixel on each side on average, so the extents get one pixel added.
    """
    basis = plane_basis(plane.normal)
    uv = ((outline_points - plane.centroid) @ basis.T).astype(np.float32)
    (cu, cv), (a, b), angle = cv2.minAreaRect(uv)
    theta = np.radians(angle)
    axes2 = np.array([[np.cos(theta), np.sin(theta)], [-np.sin(theta), np.cos(theta)]])
    extents = np.array([a, b], float) + pixel_size_m
    axes = axes2 @ basis
    axes[1] = np.cross(plane.normal, axes[0])
    fill = area_px * pixel_size_m ** 2 / max(float(np.prod(extents)), 1e-12)
    return plane.centroid + np.array([cu, cv]) @ basis, axes, extents, float(fill)


def probe_sides(centre: np.ndarray, axes: np.ndarray, extents: np.ndarray, depth: np.ndarray, K: np.ndarray,
                camera_T_world: np.ndarray, pixel_size_m: float, samples: int = 12) -> tuple[np.ndarray, bool]:
    """Which sides of a rectangle are open, ``(2, 2)`` bool, and whether the border or a hole cuts one.

    ``depth`` ``(H, W)`` (m, NaN none), ``K`` intrinsics, ``camera_T_world`` ``(4, 4)``.
    """
    height, width = depth.shape
    along = (np.arange(samples) + 0.5) / samples - 0.5  # fractions of the side, avoiding the corners
    probes = []
    for a in range(2):
        for sign in (-1, 1):
            offset = sign * (extents[a] / 2 + PROBE_OFFSET_PX * pixel_size_m)
            probes.append(centre + offset * axes[a] + np.outer(along * extents[1 - a] * 0.9, axes[1 - a]))
    camera = np.concatenate(probes) @ camera_T_world[:3, :3].T + camera_T_world[:3, 3]  # (4 samples, 3)
    u = np.rint(K[0, 0] * camera[:, 0] / camera[:, 2] + K[0, 2]).astype(int)
    v = np.rint(K[1, 1] * camera[:, 1] / camera[:, 2] + K[1, 2]).astype(int)
    inside = (u >= 0) & (u < width) & (v >= 0) & (v < height) & (camera[:, 2] > 0)
    measured = np.full(len(camera), np.nan)
    measured[inside] = depth[v[inside], u[inside]]
    missing = ~np.isfinite(measured)
    blocked = missing | (measured < camera[:, 2] - PROBE_TOLERANCE_M)
    open_sides = (blocked.reshape(2, 2, samples).mean(axis=-1) > OPEN_FRACTION)
    cut = bool((missing.reshape(4, samples).mean(axis=-1) > OPEN_FRACTION).any())
    return open_sides, cut

def measure_face(outline_points: np.ndarray, area_px: int, plane: Plane, depth: np.ndarray, K: np.ndarray,
                 camera_T_world: np.ndarray) -> FaceRectangle:
    """Rectangle and open sides of a face on ``plane``: ``(n, 3)`` outline world points, ``area_px`` pixels.

    The pixel footprint is the face's mean depth over the focal length, stretched by the slant of the
    face to the line of sight.
    """
    camera_centroid = camera_T_world[:3, :3] @ plane.centroid + camera_T_world[:3, 3]
    view = camera_centroid / np.linalg.norm(camera_centroid)
    slant = max(abs(float(view @ (camera_T_world[:3, :3] @ plane.normal))), 0.2)
    pixel_size = float(camera_centroid[2] / K[0, 0] / np.sqrt(slant))
    centre, axes, extents, fill = fit_rectangle(outline_points, area_px, plane, pixel_size)
    open_sides, cut = probe_sides(centre, axes, extents, depth, K, camera_T_world, pixel_size)
    return FaceRectangle(centre=centre, axes=axes, extents=extents, normal=plane.normal, open_sides=open_sides,
                         cut_by_border=cut, fill=fill)
