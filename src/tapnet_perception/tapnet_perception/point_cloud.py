"""Organised point clouds: depth pixels back-projected to world points, and their surface normals.

"Organised" means the cloud keeps the image layout, ``(H, W, 3)``, so that neighbours in the image are
neighbours on the surface unless a depth edge lies between them; segmentation relies on that.
"""
from __future__ import annotations

import cv2
import numpy as np


def backproject(depth: np.ndarray, K: np.ndarray, world_T_camera: np.ndarray) -> np.ndarray:
    """World points of every pixel: ``(H, W)`` depth (m, NaN = no return) -> ``(H, W, 3)`` float32 (m).

    Pixel (u, v) with depth Z is the camera point ``Z * K^-1 (u, v, 1)``; NaN depth gives NaN points.
    """
    height, width = depth.shape
    ray_x = ((np.arange(width) - K[0, 2]) / K[0, 0]).astype(np.float32)[None, :]
    ray_y = ((np.arange(height) - K[1, 2]) / K[1, 1]).astype(np.float32)[:, None]
    z = depth.astype(np.float32)
    rotation, origin = world_T_camera[:3, :3].astype(np.float32), world_T_camera[:3, 3].astype(np.float32)
    points = np.empty((height, width, 3), np.float32)
    for c in range(3):  # world_c = R[c] . (x, y, z) + t[c], one plane at a time: no (H, W, 3) temporaries
        points[..., c] = z * (rotation[c, 0] * ray_x + rotation[c, 1] * ray_y + rotation[c, 2]) + origin[c]
    return points


def denoise_depth(depth: np.ndarray, diameter_px: int, sigma_m: float) -> np.ndarray:
    """Edge-preserving smoothing of a depth image ``(H, W)`` (m, NaN = no return): a bilateral filter.

    Neighbours within ``diameter_px`` are averaged with weights that fall off with their depth difference
    (``sigma_m``), so a flat face loses most of its sensor noise while a step between two surfaces several
    ``sigma_m`` apart stays a step. Holes stay holes and do not leak into their neighbours (their zero depth
    is far outside any ``sigma_m`` of a real return).
    """
    valid = np.isfinite(depth)
    smooth = cv2.bilateralFilter(np.where(valid, depth, 0).astype(np.float32), diameter_px, sigma_m, diameter_px / 2)
    return np.where(valid, smooth, np.nan).astype(np.float32)


def smooth_points(points: np.ndarray, radius_px: int) -> np.ndarray:
    """Box-filtered organised cloud ``(H, W, 3)``: the mean of valid points in a square of ``2 r + 1`` px.

    NaN points are left out of each mean instead of spreading; a pixel with no valid neighbour stays NaN.
    Averaging k^2 pixels divides sensor noise by k, which is what makes normals from differences usable.
    """
    valid = np.isfinite(points[..., 0]).astype(np.float32)
    filled = np.where(valid[..., None] > 0, points, 0.0).astype(np.float32)
    size = (2 * radius_px + 1, 2 * radius_px + 1)
    weight = cv2.boxFilter(valid, -1, size, normalize=False, borderType=cv2.BORDER_CONSTANT)
    total = cv2.boxFilter(filled, -1, size, normalize=False, borderType=cv2.BORDER_CONSTANT)
    with np.errstate(invalid="ignore", divide="ignore"):
        smooth = total / weight[..., None]
    smooth[valid == 0] = np.nan
    return smooth


def estimate_normals(points: np.ndarray, step_px: int, camera_position: np.ndarray) -> np.ndarray:
    """Unit normals ``(H, W, 3)`` from central differences ``step_px`` apart, turned towards the camera.

    ``points``: organised world cloud (smoothed first for noisy sensors); ``camera_position``: ``(3,)``
    world position of the optical centre, which fixes the sign so every visible face's normal points
    outward. Pixels within ``step_px`` of the border or of a hole get NaN.
    """
    s = step_px
    du = np.full_like(points, np.nan)
    dv = np.full_like(points, np.nan)
    du[:, s:-s] = points[:, 2 * s:] - points[:, :-2 * s]
    dv[s:-s] = points[2 * s:] - points[:-2 * s]
    normals = np.cross(du, dv)
    with np.errstate(invalid="ignore", divide="ignore"):
        normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    towards_camera = np.einsum("hwc,hwc->hw", normals, camera_position - points)
    normals[towards_camera < 0] *= -1
    return normals
