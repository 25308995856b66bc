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
def _cell_edges(change):
    """Cell edges from a per-coordinate change flag, and the cell of every grid coordinate."""
    edges = np.flatnonzero(change).astype(np.int32)
    cell = np.empty(len(change), dtype=np.int32)
    c = -1
    for u in range(len(change)):
        if change[u]:
            c += 1
        cell[u] = c
    return edges, cell


@numba.njit(cache=True)
def _compress(h, key):
    """Numba core of :func:`compress`: edges and cell maps per axis, compressed ``h`` and ``key``."""
    length, width = h.shape
    x_change = np.zeros(length + 1, dtype=np.bool_)
    y_change = np.zeros(width + 1, dtype=np.bool_)
    x_change[0] = x_change[length] = y_change[0] = y_change[width] = True
    for x in range(length):
        for y in range(width):
            if x + 1 < length and not x_change[x + 1] and (h[x + 1, y] != h[x, y] or key[x + 1, y] != key[x, y]):
                x_change[x + 1] = True
            if y + 1 < width and (h[x, y + 1] != h[x, y] or key[x, y + 1] != key[x, y]):
                y_change[y + 1] = True
    xs, x_cell = _cell_edges(x_change)
    ys, y_cell = _cell_edges(y_change)
    hc = np.empty((len(xs) - 1, len(ys) - 1), dtype=h.dtype)
    kc = np.empty((len(xs) - 1, len(ys) - 1), dtype=key.dtype)
    for i in range(len(xs) - 1):
        for j in range(len(ys) - 1):
            hc[i, j] = h[xs[i], ys[j]]
            kc[i, j] = key[xs[i], ys[j]]
    return xs, x_cell, ys, y_cell, hc, kc


def compress(h: np.ndarray, labels: np.ndarray | None = None) -> CompressedHeightmap:
    """Compress a height map ``(L, W)`` at the rows and columns where it (or ``labels``) changes.

    ``labels`` ``(L, W)``, optional, tells apart touching regions of one height, such as two boxes
    whose tops are level; the stability rule needs to know which box carries a load.
    """
    xs, x_cell, ys, y_cell, hc, lc = _compress(h, h if labels is None else labels)
    return CompressedHeightmap(xs=xs, ys=ys, h=hc, x_cell=x_cell, y_cell=y_cell,
                               labels=None if labels is None else lc)
