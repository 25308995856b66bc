"""Analytic RGBD frames of boxes on a table, by ray casting: exact depth for tests, no simulator needed.

Each pixel's ray through the pinhole is intersected with the table plane ``z = support_z`` and with every
box (slab method on its oriented box); the nearest hit gives the depth and the colour. Boxes are drawn in
one flat colour each, optionally with a darker border band on every face (as printed cardboard).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .rgbd import RgbdFrame

TABLE_RGB = (150, 150, 145)
"""Colour of the table."""


@dataclass(frozen=True)
class SyntheticBox:
    """A box to draw."""

    size: tuple[float, float, float]
    """Extents along local X, Y, Z (m)."""
    world_T_box: np.ndarray
    """(4, 4) centre pose."""
    rgb: tuple[int, int, int] = (200, 120, 60)
    """Face colour."""
    border_fraction: float = 0.0
    """Width of a darker band along each face edge, as a fraction of the face side (0: none)."""


def top_down_camera(centre_xy, height_m: float, width: int = 640, rows: int = 480,
                    focal_px: float = 600.0) -> tuple[np.ndarray, np.ndarray]:
    """``(K, world_T_camera)`` of a camera ``height_m`` above ``(x, y, 0)`` looking straight down.

    Image right is world -y and image down is world -x, like the simulated cell's source camera.
    """
    K = np.array([[focal_px, 0, (width - 1) / 2], [0, focal_px, (rows - 1) / 2], [0, 0, 1.0]])
    world_T_camera = np.eye(4)
    world_T_camera[:3, :3] = np.array([[0, -1, 0], [-1, 0, 0], [0, 0, -1]], float)
    world_T_camera[:3, 3] = [centre_xy[0], centre_xy[1], height_m]
    return K, world_T_camera


def render(boxes: list[SyntheticBox], K: np.ndarray, world_T_camera: np.ndarray, support_z: float,
           width: int = 640, height: int = 480) -> RgbdFrame:
    """The frame a perfect RGBD camera would take of ``boxes`` on the table (NaN depth: nothing hit)."""
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    rays_camera = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)
    rays = rays_camera.reshape(-1, 3) @ world_T_camera[:3, :3].T  # world direction, camera z = 1
    origin = world_T_camera[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_best = np.where(rays[:, 2] < 0, (support_z - origin[2]) / rays[:, 2], np.inf)
    color = np.tile(np.array(TABLE_RGB, np.uint8), (len(rays), 1))
    for box in boxes:
        t, rgb = _hit(box, origin, rays)
        nearer = t < t_best
        t_best[nearer] = t[nearer]
        color[nearer] = rgb[nearer]
    depth = np.where(np.isfinite(t_best), t_best, np.nan).reshape(height, width).astype(np.float32)
    return RgbdFrame(color=color.reshape(height, width, 3), depth=depth, K=K, world_T_camera=world_T_camera,
                     support_z=support_z)


def _hit(box: SyntheticBox, origin: np.ndarray, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ray parameter of the entry into ``box`` (inf: miss) and the colour there, per ray."""
    rotation, centre = box.world_T_box[:3, :3], box.world_T_box[:3, 3]
    half = np.asarray(box.size, float) / 2
    start = rotation.T @ (origin - centre)
    direction = rays @ rotation
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - start) / direction
        t2 = (half - start) / direction
    t_near = np.minimum(t1, t2)
    t_enter = np.nanmax(t_near, axis=1)
    t_exit = np.nanmin(np.maximum(t1, t2), axis=1)
    hit = (t_enter <= t_exit) & (t_enter > 0)
    t = np.where(hit, t_enter, np.inf)
    rgb = np.tile(np.array(box.rgb, np.uint8), (len(rays), 1))
    if box.border_fraction > 0:
        local = start + direction * np.where(hit, t_enter, 0)[:, None]
        entry_axis = np.nanargmax(t_near, axis=1)
        fraction = np.abs(local) / half  # 1 on the face the ray enters
        fraction[np.arange(len(rays)), entry_axis] = 0
        band = fraction.max(axis=1) > 1 - 2 * box.border_fraction
        rgb[band & hit] = (np.array(box.rgb) * 0.6).astype(np.uint8)
    return t, rgb
