"""Pinhole RGBD cameras rendered by pybullet, with OpenCV-convention intrinsics K and extrinsics.

Camera frame (OpenCV): x right, y down, z forward along the optical axis; a camera-frame point (X, Y, Z)
lands on pixel u = fx X / Z + cx, v = fy Y / Z + cy, pixel (0, 0) being the centre of the top-left pixel.
pybullet wants OpenGL matrices instead (camera looking along -z, y up, clip space [-1, 1] spanning pixel
edges); `gl_view_matrix` and `gl_projection_matrix` build them from exactly the same K and world_T_camera,
so that what the renderer draws and what K predicts agree to the pixel.
"""
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
import pybullet as p

from tapnet_sim.config import CameraConfig, DepthNoiseConfig
from tapnet_sim.depth_noise import noisy_depth
from tapnet_sim.renderer import Renderer

GL_T_CV = np.diag([1.0, -1.0, -1.0, 1.0])
"""OpenGL camera frame from OpenCV camera frame: y and z flip."""


class CameraError(RuntimeError):
    """A camera's configuration or view is unusable (degenerate pose, nothing in view)."""


@dataclass(frozen=True)
class RgbdFrame:
    """One capture."""

    color: np.ndarray
    """(H, W, 3) uint8 RGB."""
    depth: np.ndarray
    """(H, W) float32 metres along the optical axis; NaN where nothing was hit within the far plane."""
    segmentation: Optional[np.ndarray]
    """(H, W) int32 box id of each pixel, -1 where no box shows (evaluation only: no real sensor gives it);
    None when the capture did not ask for it."""


def look_at(eye_m, target_m, up_world) -> np.ndarray:
    """(4, 4) world_T_camera, OpenCV convention, for a camera at `eye_m` looking at `target_m`."""
    eye, target, up = (np.asarray(v, float) for v in (eye_m, target_m, up_world))
    z = target - eye
    if np.linalg.norm(z) < 1e-9:
        raise CameraError(f"camera eye {tuple(eye)} and target {tuple(target)} coincide")
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-6:
        raise CameraError(f"camera up_world {tuple(up)} is parallel to its viewing direction {tuple(z)}")
    x /= np.linalg.norm(x)
    world_T_camera = np.eye(4)
    world_T_camera[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    world_T_camera[:3, 3] = eye
    return world_T_camera


def intrinsics(config: CameraConfig) -> np.ndarray:
    """(3, 3) K with the principal point at the image centre, (W - 1) / 2, (H - 1) / 2 in pixel coordinates."""
    return np.array([[config.fx, 0.0, (config.width - 1) / 2],
                     [0.0, config.fy, (config.height - 1) / 2],
                     [0.0, 0.0, 1.0]])


def gl_view_matrix(world_T_camera: np.ndarray) -> list[float]:
    """pybullet view matrix (16 floats, column-major): OpenGL camera from world."""
    gl_T_world = GL_T_CV @ np.linalg.inv(world_T_camera)
    return gl_T_world.flatten(order="F").tolist()


def gl_projection_matrix(K: np.ndarray, width: int, height: int, near_m: float, far_m: float) -> list[float]:
    """pybullet projection matrix (16 floats, column-major) equivalent to K for a width x height image."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    projection = np.array([
        [2 * fx / width, 0.0, 1 - (2 * cx + 1) / width, 0.0],
        [0.0, 2 * fy / height, (2 * cy + 1) / height - 1, 0.0],
        [0.0, 0.0, -(far_m + near_m) / (far_m - near_m), -2 * far_m * near_m / (far_m - near_m)],
        [0.0, 0.0, -1.0, 0.0]])
    return projection.flatten(order="F").tolist()


def depth_from_buffer(buffer: np.ndarray, near_m: float, far_m: float) -> np.ndarray:
    """OpenGL depth buffer values in [0, 1] to float32 metres along the optical axis, NaN at the far plane.

    Computed in float32, the buffer's own precision: at 0.1-3 m clipping planes the rounding is a few
    micrometres, far below one depth-buffer step.
    """
    buffer = np.asarray(buffer, np.float32)
    depth = np.float32(far_m * near_m) / (np.float32(far_m) - np.float32(far_m - near_m) * buffer)
    depth[buffer >= 1.0] = np.nan
    return depth


class RgbdCamera:
    """A camera of `config` in pybullet client `client`, named `name` in errors and files."""

    def __init__(self, client: int, name: str, config: CameraConfig, renderer: Renderer,
                 noise: Optional[DepthNoiseConfig] = None):
        self.client = client
        self.name = name
        self.config = config
        self.renderer = renderer
        self.noise = noise
        self.K = intrinsics(config)
        self.world_T_camera = look_at(config.eye_m, config.target_m, config.up_world)
        self._view = gl_view_matrix(self.world_T_camera)
        self._projection = gl_projection_matrix(self.K, config.width, config.height, config.near_m, config.far_m)

    def capture(self, box_bodies: Sequence[int], rng: Optional[np.random.Generator] = None,
                segmentation: bool = True) -> RgbdFrame:
        """Render colour, depth and (with `segmentation`) box-id segmentation; `box_bodies[i]` is the pybullet
        body of box i. Without `segmentation` the renderer skips the mask pass (ER_NO_SEGMENTATION_MASK).

        Depth noise is added when the camera has a noise model; it is drawn from `rng`, which must then be
        given. Raises CameraError when nothing at all is in view: an empty image is a configuration fault.
        """
        config = self.config
        _, _, rgba, buffer, bodies = p.getCameraImage(
            config.width, config.height, self._view, self._projection, renderer=self.renderer.flag,
            flags=0 if segmentation else p.ER_NO_SEGMENTATION_MASK, physicsClientId=self.client)
        shape = (config.height, config.width)
        buffer = np.reshape(buffer, shape)
        if buffer.min() >= 1.0:
            raise CameraError(f"camera '{self.name}' at {config.eye_m} looking at {config.target_m} sees nothing "
                              f"within {config.far_m} m")
        depth = depth_from_buffer(buffer, config.near_m, config.far_m)
        if self.noise is not None:
            if rng is None:
                raise ValueError(f"camera '{self.name}' has a depth noise model: pass a seeded rng to capture()")
            depth = noisy_depth(depth, self.noise, rng)
        color = np.reshape(np.asarray(rgba, np.uint8), (*shape, 4))[..., :3].copy()
        ids = _box_ids(np.reshape(np.asarray(bodies), shape), box_bodies) if segmentation else None
        return RgbdFrame(color, depth, ids)

    def project(self, points_world: np.ndarray) -> np.ndarray:
        """(n, 3) world points (m) to (n, 2) pixel coordinates (u, v) and their (n,) depth Z in m, as (n, 3)."""
        camera_T_world = np.linalg.inv(self.world_T_camera)
        points_camera = points_world @ camera_T_world[:3, :3].T + camera_T_world[:3, 3]
        uvw = points_camera @ self.K.T
        return np.column_stack([uvw[:, :2] / uvw[:, 2:], points_camera[:, 2]])


def _box_ids(bodies: np.ndarray, box_bodies: Sequence[int]) -> np.ndarray:
    """pybullet body ids (H, W) to box ids (H, W) int32: -1 for background and for non-box bodies."""
    lookup = np.full(max([*box_bodies, int(bodies.max()), 0]) + 2, -1, np.int32)
    lookup[np.asarray(box_bodies, int) + 1] = np.arange(len(box_bodies), dtype=np.int32)
    return lookup[bodies.astype(np.int64) + 1]
