"""One RGBD frame with its camera model, as perception receives it from any source.

Frames: the camera frame follows OpenCV (x right, y down, z forward along the optical axis); the world
frame has z up. ``world_T_camera`` maps camera coordinates to world coordinates (metres). Depth is the
distance along the optical axis (metres), NaN where the sensor gave no return; a zero or negative depth is
treated as no return too, as most drivers write 0 for holes.

A folder written by any source holds ``color.png`` (8-bit RGB), ``depth.npy`` (float32 m) and
``camera.json`` (``width``, ``height``, ``K`` 9 numbers row-major, ``world_T_camera`` 16 numbers row-major,
``table_z`` the support surface height in world metres).
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass

import cv2
import numpy as np

MIN_VALID_FRACTION = 0.2
"""A frame whose valid depth covers less of the image than this is refused as bad input."""


class BadInput(ValueError):
    """The frame cannot be interpreted; the message becomes the ``bad_input: ...`` status."""


@dataclass(frozen=True)
class RgbdFrame:
    """A colour image, a registered depth image and the camera that took them."""

    color: np.ndarray
    """(H, W, 3) uint8 RGB."""
    depth: np.ndarray
    """(H, W) float32 metres along the optical axis; NaN (or <= 0) where there is no return."""
    K: np.ndarray
    """(3, 3) pinhole intrinsics in pixels; pixel (0, 0) is the centre of the top-left pixel."""
    world_T_camera: np.ndarray
    """(4, 4) pose of the OpenCV camera frame in the world frame (m)."""
    support_z: float
    """World height of the support surface (table top) the boxes stand on (m)."""

    @property
    def shape(self) -> tuple[int, int]:
        """Image (height, width) in pixels."""
        return self.depth.shape


def checked(frame: RgbdFrame, min_valid_fraction: float = MIN_VALID_FRACTION) -> RgbdFrame:
    """``frame`` with depth cleaned (non-positive and infinite read NaN), or ``BadInput`` naming the fault.

    Checks what would otherwise turn into silent nonsense: image shapes that disagree, intrinsics whose
    principal point lies outside the image (the usual symptom of K written for another resolution), a
    pose that is not rigid, and depth with almost no valid returns.
    """
    depth = np.asarray(frame.depth, dtype=np.float32)
    if depth.ndim != 2 or min(depth.shape) < 8:
        raise BadInput(f"depth must be a 2-D image, got shape {depth.shape}")
    color = np.asarray(frame.color)
    if color.shape[:2] != depth.shape:
        raise BadInput(f"colour image {color.shape[:2]} and depth {depth.shape} differ in size")
    K = np.asarray(frame.K, dtype=np.float64)
    height, width = depth.shape
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise BadInput(f"K must be a finite 3x3 matrix with positive focal lengths, got {K.tolist()}")
    if not (0 <= K[0, 2] <= width - 1 and 0 <= K[1, 2] <= height - 1):
        raise BadInput(f"principal point ({K[0, 2]:.1f}, {K[1, 2]:.1f}) lies outside the {width}x{height} "
                       "image: K does not belong to this image size")
    pose = np.asarray(frame.world_T_camera, dtype=np.float64)
    if pose.shape != (4, 4) or not np.allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-4):
        raise BadInput("world_T_camera must be a 4x4 rigid transform")
    if not np.isfinite(frame.support_z):
        raise BadInput("support_z (table_z) must be finite")
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, np.nan).astype(np.float32)
    valid = float(np.count_nonzero(np.isfinite(depth))) / depth.size
    if valid < min_valid_fraction:
        raise BadInput(f"only {100 * valid:.1f}% of the depth pixels have a return (NaN or zero depth)")
    return RgbdFrame(color=color.astype(np.uint8), depth=depth, K=K, world_T_camera=pose,
                     support_z=float(frame.support_z))


def load_frame_folder(folder: str) -> RgbdFrame:
    """Read ``color.png``, ``depth.npy`` and ``camera.json`` from ``folder``; ``BadInput`` when unreadable.

    ``camera.json``'s ``width``/``height`` must match the images: a mismatch means the camera info
    belongs to another stream.
    """
    try:
        with open(os.path.join(folder, "camera.json")) as f:
            camera = json.load(f)
        depth = np.load(os.path.join(folder, "depth.npy"))
        bgr = cv2.imread(os.path.join(folder, "color.png"), cv2.IMREAD_COLOR)
        K = np.asarray(camera["K"], dtype=np.float64).reshape(3, 3)
        pose = np.asarray(camera["world_T_camera"], dtype=np.float64).reshape(4, 4)
        size = (int(camera["height"]), int(camera["width"]))
        support_z = float(camera["table_z"])
    except (OSError, KeyError, ValueError, TypeError, json.JSONDecodeError) as error:
        raise BadInput(f"cannot read frame folder {folder}: {error}") from error
    if bgr is None:
        raise BadInput(f"cannot read {os.path.join(folder, 'color.png')}")
    if tuple(depth.shape) != size:
        raise BadInput(f"camera.json says {size[1]}x{size[0]} but depth.npy is {depth.shape[1]}x{depth.shape[0]}")
    return RgbdFrame(color=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth=depth, K=K, world_T_camera=pose,
                     support_z=support_z)
