"""The target container's height map and EMS from one depth frame (paper sec. 3.1, "Target container").

Frames: ``world_T_container`` places the container grid frame: origin at the inner floor's min corner, x
along the inner length L, y along the width W, z up (the frame ``heightmap.py`` describes). Cell
``[x, y]`` is the column ``[x, x+1) x [y, y+1)`` units; one unit is ``metres_per_unit`` metres.

Only upward-facing surface points (smoothed normal within ``max_tilt_deg`` of the container's z) vote
for heights: the side faces of boxes and the walls' inner faces stand exactly on cell boundaries, and
their points would otherwise leak a box's full height into the neighbouring cell. A cell's height is
the ``top_quantile`` of its votes, rounded to the nearest unit, so single noisy points do not raise it.

Cells with no vote (hidden behind a tall box in perspective, or no depth return there) are filled
*conservatively*, as occupied up to the highest observed cell within ``fill_radius_cells`` (what hides a
cell from an overhead camera is a taller neighbour), and up to the full container height where no cell
nearby was observed. The policy then never plans into space nobody saw empty; ``observed`` tells which
cells were measured.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .ems import compute_ems
from .point_cloud import backproject, estimate_normals, smooth_points
from .rgbd import BadInput, RgbdFrame, checked


@dataclass(frozen=True)
class ContainerGrid:
    """Where the container is and how its grid maps to metres."""

    world_T_container: np.ndarray
    """(4, 4) pose of the container grid frame (inner floor min corner, axes along L, W, up) in world (m)."""
    inner_size_units: tuple[int, int, int]
    """Inner length L, width W and height H in grid units."""
    metres_per_unit: float = 0.004
    """Edge of one grid unit (m); the packing core's one conversion (4 mm by default)."""


@dataclass(frozen=True)
class ContainerPerceptionConfig:
    """Thresholds of the height map."""

    max_tilt_deg: float = 60.0
    """Points on surfaces tilted more than this from horizontal do not vote for heights (the walls and box
    sides are at 90 degrees; a wide margin keeps the points near box edges, whose normals smoothing bends)."""
    top_quantile: float = 0.9
    """A cell's height is this quantile of its votes."""
    fill_radius_cells: int = 4
    """Unobserved cells take the highest observed height within this many cells ..."""
    smooth_radius_px: int = 1
    """Half side of the box filter applied to the cloud before normals are taken (a narrow one keeps the
    blurred band along box edges, whose points cannot vote, narrower than a cell)."""


@dataclass(frozen=True)
class ContainerView:
    """The container as perception sees it."""

    status: str
    """'ok', 'partly_unobserved' (some cells were filled conservatively) or 'bad_input: <why>'."""
    heightmap: np.ndarray | None
    """(L, W) int32 grid units, ready for ``compute_ems``; None for bad input."""
    observed: np.ndarray | None
    """(L, W) bool: cells measured from the frame (the others were filled conservatively)."""


def container_heightmap(frame: RgbdFrame, grid: ContainerGrid,
                        config: ContainerPerceptionConfig = ContainerPerceptionConfig()) -> ContainerView:
    """Height map of the container seen in ``frame``; reports bad input in ``status`` instead of raising."""
    try:
        frame = checked(frame)
    except BadInput as error:
        return ContainerView(status=f"bad_input: {error}", heightmap=None, observed=None)
    length, width, height = (int(v) for v in grid.inner_size_units)
    container_T_camera = np.linalg.inv(grid.world_T_container) @ frame.world_T_camera
    points = backproject(frame.depth, frame.K, container_T_camera)  # container frame
    eye = container_T_camera[:3, 3]
    normals = estimate_normals(smooth_points(points, config.smooth_radius_px), 1, eye)
    upward = normals[..., 2] > np.cos(np.radians(config.max_tilt_deg))
    cell = np.floor(points[..., :2] / grid.metres_per_unit)
    inside = (upward & (cell[..., 0] >= 0) & (cell[..., 0] < length) & (cell[..., 1] >= 0)
              & (cell[..., 1] < width) & (points[..., 2] > -grid.metres_per_unit))
    index = (cell[inside][:, 0] * width + cell[inside][:, 1]).astype(np.int64)
    votes = points[inside][:, 2] / grid.metres_per_unit
    heights = _cell_quantile(index, votes, length * width, config.top_quantile)
    observed = np.isfinite(heights).reshape(length, width)
    heightmap = np.clip(np.rint(np.nan_to_num(heights, nan=0.0)), 0, height).reshape(length, width)
    if not observed.all():
        size = 2 * config.fill_radius_cells + 1
        nearby = ndimage.maximum_filter(np.where(observed, heightmap, -1), size=size, mode="constant", cval=-1)
        heightmap = np.where(observed, heightmap, np.where(nearby >= 0, nearby, height))
    status = "ok" if observed.all() else "partly_unobserved"
    return ContainerView(status=status, heightmap=heightmap.astype(np.int32), observed=observed)


def _cell_quantile(index: np.ndarray, values: np.ndarray, cells: int, q: float) -> np.ndarray:
    """``(cells,)`` the ``q`` quantile of ``values`` grouped by ``index`` (NaN for empty cells)."""
    out = np.full(cells, np.nan)
    if not len(index):
        return out
    order = np.lexsort((values, index))
    index, values = index[order], values[order]
    starts = np.flatnonzero(np.r_[True, index[1:] != index[:-1]])
    counts = np.diff(np.r_[starts, len(index)])
    out[index[starts]] = values[starts + np.floor(q * (counts - 1)).astype(np.int64)]
    return out


def container_ems(frame: RgbdFrame, grid: ContainerGrid,
                  config: ContainerPerceptionConfig = ContainerPerceptionConfig()) -> tuple[ContainerView, np.ndarray]:
    """The height map and its EMS ``(M, 6)`` int32 (``ems.compute_ems``); no EMS for bad input."""
    view = container_heightmap(frame, grid, config)
    if view.heightmap is None:
        return view, np.zeros((0, 6), np.int32)
    return view, compute_ems(view.heightmap, int(grid.inner_size_units[2]))
