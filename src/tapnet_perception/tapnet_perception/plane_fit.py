"""Least-squares planes of point sets, the building block of faces (world frame, metres)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_FIT_POINTS = 1500
"""Planes are fitted to at most this many points, evenly strided: more adds time, not accuracy."""


@dataclass(frozen=True)
class Plane:
    """The plane ``normal . p = offset`` through ``centroid``; ``normal`` is a unit vector."""

    normal: np.ndarray
    """(3,) unit normal, turned towards the camera that saw the face (outward for a box face)."""
    offset: float
    """Signed distance of the plane from the world origin along ``normal`` (m)."""
    centroid: np.ndarray
    """(3,) mean of the fitted points (m)."""
    rms: float
    """Root-mean-square distance of the fitted points from the plane (m): flatness."""

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distances ``(...)`` of points ``(..., 3)`` from the plane, positive on the normal's side."""
        return points @ self.normal - self.offset


def fit_plane(points: np.ndarray, towards: np.ndarray) -> Plane:
    """Total-least-squares plane of ``(n, 3)`` points (n >= 3), normal turned towards point ``towards``."""
    points = points[np.isfinite(points[:, 0])]
    stride = max(1, len(points) // MAX_FIT_POINTS)
    sample = points[::stride].astype(np.float64)
    centroid = sample.mean(axis=0)
    centred = sample - centroid
    eigenvalues, eigenvectors = np.linalg.eigh(centred.T @ centred / len(sample))  # ascending
    normal = eigenvectors[:, 0]
    if normal @ (towards - centroid) < 0:
        normal = -normal
    rms = float(np.sqrt(max(eigenvalues[0], 0.0)))
    return Plane(normal=normal, offset=float(normal @ centroid), centroid=centroid, rms=rms)
