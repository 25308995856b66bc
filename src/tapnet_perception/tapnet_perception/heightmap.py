"""The container height map (paper sec. 3.1, "Target container and EMS").

The container's free space is described by an integer height map ``h`` of shape ``(L, W)``: ``h[x, y]``
is the top of whatever occupies the unit column ``[x, x+1) x [y, y+1)``, in grid units, 0 for the floor.
The container frame has its origin at the inner deepest-bottom-left corner, x along the length L,
y along the width W, z up.

A height map built from boxes is piecewise constant over few rectangles, so the hot loops work on its
*compressed* form: the breakpoints where any row or column changes, and one height per compressed cell.
That is lossless, and for 20 boxes turns 100 x 100 cells into about 40 x 40.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np


def empty_heightmap(length: int, width: int) -> np.ndarray:
    """An empty container's height map, ``(length, width)`` int32 zeros."""
    return np.zeros((length, width), dtype=np.int32)


def validate_heightmap(h: np.ndarray, height: int) -> np.ndarray:
    """Check a height map from any source (perception included) and return it as int32.

    Raises ``ValueError`` naming the problem: wrong rank, NaN, negative cells or cells above the
    container's ``height``.
    """
    h = np.asarray(h)
    if h.ndim != 2 or min(h.shape) == 0:
        raise ValueError(f"height map must be a non-empty 2-D array, got shape {h.shape}")
    if np.issubdtype(h.dtype, np.floating) and not np.all(np.isfinite(h)):
        raise ValueError("height map holds NaN or infinite cells")
    if h.min() < 0 or h.max() > height:
        raise ValueError(f"height map values must lie in [0, {height}], got [{h.min()}, {h.max()}]")
    return np.ascontiguousarray(h, dtype=np.int32)


@dataclass(frozen=True)
class CompressedHeightmap:
    """A lossless coarse view of a height map.

    ``xs`` ``(nx + 1,)`` and ``ys`` ``(ny + 1,)`` are the cell edges in grid units (``xs[0] = 0``,
    ``xs[-1] = L``); ``h`` ``(nx, ny)`` is the height of each compressed cell; ``x_cell`` ``(L + 1,)``
    maps a grid coordinate to the compressed cell that starts at or contains it (``x_cell[L] = nx``).
    ``labels`` ``(nx, ny)`` is the compressed label map when one was given (which box is on top), else
    ``None``.
    """

    xs: np.ndarray
    ys: np.ndarray
    h: np.ndarray
    x_cell: np.ndarray
    y_cell: np.ndarray
    labels: np.ndarray | None = None


@numba.njit(cache=True)
def _changes(h, labels):
    """Where a row (``x_change (L-1,)``) or column (``y_change (W-1,)``) differs from the next."""
    length, width = h.shape
    x_change = np.zeros(length - 1, dtype=np.bool_)
    y_change = np.zeros(width - 1, dtype=np.bool_)
    for x in range(length):
        for y in range(width):
            if x + 1 < length and (h[x + 1, y] != h[x, y] or labels[x + 1, y] != labels[x, y]):
                x_change[x] = True
            if y + 1 < width and (h[x, y + 1] != h[x, y] or labels[x, y + 1] != labels[x, y]):
                y_change[y] = True
    return x_change, y_change


def _breakpoints(change: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    edges = np.concatenate(([0], np.flatnonzero(change) + 1, [size])).astype(np.int32)
    cell = np.repeat(np.arange(len(edges), dtype=np.int32), np.append(np.diff(edges), 1))
    return edges, cell


def compress(h: np.ndarray, labels: np.ndarray | None = None) -> CompressedHeightmap:
    """Compress a height map ``(L, W)`` at the rows and columns where it (or ``labels``) changes.

    ``labels`` ``(L, W)``, optional, tells apart touching regions of one height, such as two boxes
    whose tops are level; the stability rule needs to know which box carries a load.
    """
    length, width = h.shape
    x_change, y_change = _changes(h, h if labels is None else labels)
    xs, x_cell = _breakpoints(x_change, length)
    ys, y_cell = _breakpoints(y_change, width)
    hc = np.ascontiguousarray(h[xs[:-1]][:, ys[:-1]])
    lc = None if labels is None else np.ascontiguousarray(labels[xs[:-1]][:, ys[:-1]])
    return CompressedHeightmap(xs=xs, ys=ys, h=hc, x_cell=x_cell, y_cell=y_cell, labels=lc)
