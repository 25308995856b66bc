"""Casual drops: where and in which pose the next box falls onto the pile in the source area.

A person emptying cartons into a walled tray lets each one go just above the lowest part of the pile,
roughly flat and roughly lined up with the tray but never squared up. `height_map` reads the pile from the
simulator's ground truth (the boxes' poses) and `choose_drop` picks, for a box in a casual orientation
(random face of its two largest down, random small yaw and tilt), a spot over the lowest, flattest part of
the pile where the box's whole footprint lies inside the area, and the height that leaves `DROP_CLEARANCE_M`
between its lowest corner and the pile. Boxes that fall a few millimetres onto a spot that bears them come
to rest where they land instead of tumbling over the walls.
"""
from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.ndimage import maximum_filter1d
from scipy.spatial.transform import Rotation

from tapnet_sim.config import AreaConfig

HEIGHT_MAP_CELL_M = 0.01
"""Side of one height-map cell (m): the pile's height is read on one vertical line a cell."""
DROP_CLEARANCE_M = 0.003
"""Gap between a dropped box's lowest corner and the highest surface under its footprint (m)."""
TILT_MAX_RAD = np.radians(8.0)
"""Largest tilt of a dropped box away from lying on a face (rad), about a random horizontal axis."""
YAW_MAX_RAD = np.radians(15.0)
"""Largest yaw of a dropped box away from the area's edges (rad), either way: a box let go by hand is
roughly lined up with the tray, so that the pile packs densely enough to stay between the walls."""
UNEVEN_WEIGHT = 1.0
"""How much a spot's unevenness (highest minus mean surface under the footprint, m) counts against it,
added to its support height: a box dropped over a gap tips into it and may slide off the pile. Higher
weights (3 was tried) pile boxes into towers on the flattest tops instead of filling the gaps."""
LOW_SPOT_TOLERANCE_M = 0.02
"""Spots that score at most this much above the lowest one count as equally low (m); among them the box
goes nearest a corner of the area drawn at random, so that the pile packs against the walls and itself."""
BEARING_TOLERANCE_M = 0.01
"""A quarter of a box's footprint bears it where its highest surface is within this of the support (m)."""
TIPPING_PENALTY_M = 0.05
"""Added to the score of a spot where some quarter of the footprint does not bear the box (m), a third of
a box's height: a box whose centre of mass may hang over a gap tips, so it rather goes a little higher where
it lies flat, but not a whole layer (that builds towers); the walls (`AreaConfig.wall_height_m`) keep the
boxes that tip in the area."""
PUT_BACK_TIPPING_PENALTY_M = 1.0
"""`TIPPING_PENALTY_M` for a box put back after it fell out (m): higher than any pile, so that it goes only
where every quarter bears it, unless no such spot is left."""
BATCH_GAP_CELLS = 1
"""Cells kept free around a box's window for the rest of its batch, so that boxes falling together do not
touch on the way down."""
ORIENTATION_TRIES = 6
"""Casual orientations drawn for each box; it drops in the one that finds the lowest spot. Where none fits
the area (a long box yawed), it lies axis-aligned."""

FACE_TURNS = Rotation.create_group("O").as_matrix()
"""(24, 3, 3): the rotations that map a box's axes onto the world's: which face is down, which way it points."""


@dataclass(frozen=True)
class HeightMap:
    """The highest surface over a grid of cells covering the source area, world frame."""

    min_xy: np.ndarray
    """(2,) world x, y of the area's min corner (m); cell (i, j) spans min_xy + cell_m * ([i, i+1], [j, j+1])."""
    cell_m: float
    """Side of a cell (m)."""
    top_z: np.ndarray
    """(nx, ny) world z of the highest surface over each cell's centre (m); the table top where no box is."""


def height_map(world_T_boxes: np.ndarray, half_sizes_m: np.ndarray, area: AreaConfig, table_z: float,
               cell_m: float = HEIGHT_MAP_CELL_M) -> HeightMap:
    """The pile of boxes with (n, 4, 4) poses and (n, 3) half sides (m) over the source area, from the poses.

    Over each cell centre a vertical line meets box b, if at all, where it lies inside all three of the box's
    slabs |axis_k . (point - centre)| <= half_k; the top of that interval is the box's surface there. Only
    boxes count (ground truth, not rays): the robot or anything else above the area does not hide the pile.
    """
    min_xy = np.asarray(area.centre_xy_m) - np.asarray(area.size_xy_m) / 2
    counts = np.floor(np.asarray(area.size_xy_m) / cell_m + 1e-9).astype(int)
    xs, ys = (min_xy[k] + cell_m * (np.arange(counts[k]) + 0.5) for k in range(2))
    xy = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 1, 1, 2)
    axes = np.swapaxes(np.asarray(world_T_boxes)[:, :3, :3], 1, 2)
    centres = np.asarray(world_T_boxes)[:, :3, 3]
    # Along the line (x, y, z): axis_k . (point - centre) = slope * z + offset, with slope = axis_k[z].
    slope = np.where(np.abs(axes[..., 2]) < 1e-12, 1e-12, axes[..., 2])
    offset = np.sum(axes[..., :2] * (xy - centres[:, None, :2]), axis=-1) - axes[..., 2] * centres[:, None, 2]
    half = np.asarray(half_sizes_m)
    ends = np.stack([(-half - offset) / slope, (half - offset) / slope])
    low, high = ends.min(axis=0).max(axis=-1), ends.max(axis=0).min(axis=-1)
    tops = np.where(low <= high, high, -np.inf)
    return HeightMap(min_xy, cell_m, np.maximum(tops.max(axis=-1, initial=-np.inf), table_z).reshape(counts))


def casual_orientation(size_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(3, 3) world_R_box for a box of (3,) `size_m`: one of its two largest faces down and a random quarter
    turn (one of the 8 `FACE_TURNS` that stand its shortest side upright), a yaw up to `YAW_MAX_RAD` either
    way and a tilt up to `TILT_MAX_RAD`: how a carton lands when it is let go flat, and the lowest pile the
    boxes can make."""
    flat = np.flatnonzero(np.abs(FACE_TURNS[:, 2, int(np.argmin(size_m))]) > 0.5)
    heading = rng.uniform(0.0, 2 * np.pi)
    yaw = [0.0, 0.0, rng.uniform(-YAW_MAX_RAD, YAW_MAX_RAD)]
    tilt = rng.uniform(0.0, TILT_MAX_RAD) * np.array([np.cos(heading), np.sin(heading), 0.0])
    tilt_R, yaw_R = Rotation.from_rotvec([tilt, yaw]).as_matrix()
    return tilt_R @ yaw_R @ FACE_TURNS[rng.choice(flat)]


def choose_drop(pile: HeightMap, size_m: np.ndarray, rng: np.random.Generator,
                taken: Optional[np.ndarray] = None, to_centre: bool = False) -> Optional[np.ndarray]:
    """(4, 4) world_T_box for a box of (3,) `size_m` let go over the lowest spot of the pile, or None.

    The box is tried in `ORIENTATION_TRIES` casual orientations, as a person turns a carton to fit a gap.
    In each, its world bounding box covers a window of whole cells inside the area; the window's support is
    the highest surface in it, and its score that plus `UNEVEN_WEIGHT` times its unevenness, plus
    `TIPPING_PENALTY_M` where a quarter of the window has nothing within `BEARING_TOLERANCE_M` of the
    support. Among the windows of all orientations that score within `LOW_SPOT_TOLERANCE_M` of the lowest,
    the box goes to the one whose centre is nearest a randomly drawn corner of the area, so that it settles
    against the walls or the boxes already there (or, `to_centre`, nearest the area's centre: for a box put
    back after it fell out, away from the edge it fell over). `taken` is an (nx, ny) bool mask of cells that
    boxes still in the air fall onto (of the same batch): windows touching them are refused, the chosen one
    is added to it, and None is returned where every window is refused.
    """
    top = pile.top_z if taken is None else np.where(taken, np.inf, pile.top_z)
    shape = np.array(top.shape)
    rotations = [casual_orientation(size_m, rng) for _ in range(ORIENTATION_TRIES)]
    rotations = [R for R in rotations if np.all(_window(size_m, R, pile.cell_m) <= shape)] or [np.eye(3)]
    candidates = []
    for R in rotations:
        window = _window(size_m, R, pile.cell_m)
        support = _window_max(top, window)
        tipping = PUT_BACK_TIPPING_PENALTY_M if to_centre else TIPPING_PENALTY_M
        score = (support + UNEVEN_WEIGHT * (support - _window_mean(pile.top_z, window))
                 + np.where(_bears_in_every_quarter(top, window, support), 0.0, tipping))
        candidates.append((R, window, support, score))
    lowest = min(score.min() for *_, score in candidates)
    if not np.isfinite(lowest):
        return None
    target = shape / 2 if to_centre else rng.integers(2, size=2) * shape
    best_distance, best = np.inf, None
    for R, window, support, score in candidates:
        corners = np.argwhere(score <= lowest + LOW_SPOT_TOLERANCE_M)
        distances = np.linalg.norm(corners + window / 2 - target, axis=1) if len(corners) else [np.inf]
        if np.min(distances) < best_distance:
            best_distance, best = np.min(distances), (R, window, support, corners[int(np.argmin(distances))])
    R, window, support, (i, j) = best
    if taken is not None:
        gap = BATCH_GAP_CELLS
        taken[max(i - gap, 0):i + window[0] + gap, max(j - gap, 0):j + window[1] + gap] = True
    world_T_box = np.eye(4)
    world_T_box[:3, :3] = R
    world_T_box[:2, 3] = pile.min_xy + pile.cell_m * (np.array([i, j]) + window / 2)
    world_T_box[2, 3] = support[i, j] + (np.abs(R) @ np.asarray(size_m) / 2)[2] + DROP_CLEARANCE_M
    return world_T_box


def _window(size_m: np.ndarray, world_R_box: np.ndarray, cell_m: float) -> np.ndarray:
    """(2,) int cells along world x, y that the world-axis bounding box of the rotated box spans."""
    half = np.abs(world_R_box) @ (np.asarray(size_m) / 2)
    return np.ceil(2 * half[:2] / cell_m - 1e-9).astype(int)


def _window_max(top: np.ndarray, window: np.ndarray) -> np.ndarray:
    """(nx - wx + 1, ny - wy + 1) maximum of (nx, ny) `top` over each (wx, wy) window that fits inside it,
    the window given by its min-corner cell."""
    for axis, size in enumerate(window):
        top = maximum_filter1d(top, size, axis=axis, mode="nearest")
        top = np.take(top, np.arange(size // 2, top.shape[axis] - (size - 1) // 2), axis=axis)
    return top


def _window_mean(top: np.ndarray, window: np.ndarray) -> np.ndarray:
    """(nx - wx + 1, ny - wy + 1) mean of (nx, ny) `top` over each (wx, wy) window, by an integral image."""
    integral = np.pad(np.cumsum(np.cumsum(top, axis=0), axis=1), ((1, 0), (1, 0)))
    wx, wy = window
    sums = integral[wx:, wy:] - integral[:-wx, wy:] - integral[wx:, :-wy] + integral[:-wx, :-wy]
    return sums / (wx * wy)


def _bears_in_every_quarter(top: np.ndarray, window: np.ndarray, support: np.ndarray) -> np.ndarray:
    """Bool, shaped like `support`: each quarter of each (wx, wy) window of `top` reaches its support within
    `BEARING_TOLERANCE_M`, so the support polygon surrounds the box's centre and it lies without tipping."""
    quarter = np.maximum(window // 2, 1)
    highest = _window_max(top, quarter)
    nx, ny = support.shape
    bears = np.ones(support.shape, bool)
    for di in (0, window[0] - quarter[0]):
        for dj in (0, window[1] - quarter[1]):
            bears &= highest[di:di + nx, dj:dj + ny] >= support - BEARING_TOLERANCE_M
    return bears
