"""Candidate empty maximal spaces (EMS) of a container (paper sec. 3.1, Fig. 4).

An EMS is a largest empty box of the container that cannot grow along any axis (Parreno et al. 2008).
Above a height map every empty box reaches the lid, so an EMS is a footprint rectangle ``R`` with its
bottom at ``z = max h over R`` that cannot grow in x or y without meeting a cell higher than ``z``:
the *original* EMS are exactly the maximal rectangles of ``{h <= z}`` that touch height ``z``, over the
distinct heights ``z`` of the map.

The paper adds *constrained* EMS: from the left-bottom corner of each visible object top (a connected
region of one height), grow only towards +x and +y. Where the object's surroundings are lower, this
gives a space whose corner sits on the object instead of overhanging it, a well supported spot that
the original EMS miss. We grow x-first-then-y and y-first-then-x from the region's lowest-x and
lowest-y corner cells, so each visible object contributes up to four constrained EMS before
duplicates are removed.

Each EMS is ``[cx, cy, cz, dx, dy, dz]`` in grid units: its deepest-bottom-left corner and extent.
"""
from __future__ import annotations

import numba
import numpy as np

from .heightmap import CompressedHeightmap, compress

EMS_FIELDS = ("cx", "cy", "cz", "dx", "dy", "dz")


@numba.njit(cache=True)
def _maximal_rectangles(free, touch, z, out, n_out):
    """Append to ``out`` every maximal all-True rectangle of ``free`` that holds a True of ``touch``.

    ``free``, ``touch``: ``(nx, ny)`` bool. Rows are x, columns y. Each rectangle is written as
    compressed-cell bounds ``[i0, j0, i1, j1]`` (inclusive) and its bottom ``z``. Classic histogram-and-stack sweep: a
    rectangle popped at bottom row ``i`` is maximal up, left and right; it is kept when row ``i + 1``
    blocks it too. Returns the new count.
    """
    nx, ny = free.shape
    run = np.zeros(ny + 1, dtype=np.int64)
    touch_sum = np.zeros((nx + 1, ny + 1), dtype=np.int64)  # 2-D prefix sums of touch
    for i in range(nx):
        for j in range(ny):
            touch_sum[i + 1, j + 1] = (touch_sum[i, j + 1] + touch_sum[i + 1, j] - touch_sum[i, j]
                                       + (1 if touch[i, j] else 0))
    stack_start = np.empty(ny + 1, dtype=np.int64)
    stack_run = np.empty(ny + 1, dtype=np.int64)
    blocked_prefix = np.zeros(ny + 1, dtype=np.int64)
    for i in range(nx):
        for j in range(ny):
            run[j] = run[j] + 1 if free[i, j] else 0
        if i + 1 < nx:
            for j in range(ny):
                blocked_prefix[j + 1] = blocked_prefix[j] + (0 if free[i + 1, j] else 1)
        top = 0
        for j in range(ny + 1):
            r = run[j] if j < ny else 0
            start = j
            while top > 0 and stack_run[top - 1] > r:
                top -= 1
                s, h = stack_start[top], stack_run[top]
                i0, j0, j1 = i - h + 1, s, j - 1
                down_blocked = i + 1 == nx or blocked_prefix[j1 + 1] - blocked_prefix[j0] > 0
                touches = (touch_sum[i + 1, j1 + 1] - touch_sum[i0, j1 + 1]
                           - touch_sum[i + 1, j0] + touch_sum[i0, j0]) > 0
                if down_blocked and touches and n_out < out.shape[0]:
                    out[n_out, 0], out[n_out, 1], out[n_out, 2], out[n_out, 3] = i0, j0, i, j1
                    out[n_out, 4] = z
                    n_out += 1
                start = s
            if r > 0 and (top == 0 or stack_run[top - 1] < r):
                stack_start[top], stack_run[top] = start, r
                top += 1
    return n_out


@numba.njit(cache=True)
def _grow(h, i, j, z, x_first):
    """Grow a rectangle of cells ``<= z`` from corner ``(i, j)`` towards +x and +y, one axis first."""
    nx, ny = h.shape
    i1, j1 = i, j
    if x_first:
        while i1 + 1 < nx and h[i1 + 1, j] <= z:
            i1 += 1
        while j1 + 1 < ny:
            ok = True
            for a in range(i, i1 + 1):
                if h[a, j1 + 1] > z:
                    ok = False
                    break
            if not ok:
                break
            j1 += 1
    else:
        while j1 + 1 < ny and h[i, j1 + 1] <= z:
            j1 += 1
        while i1 + 1 < nx:
            ok = True
            for b in range(j, j1 + 1):
                if h[i1 + 1, b] > z:
                    ok = False
                    break
            if not ok:
                break
            i1 += 1
    return i1, j1


@numba.njit(cache=True)
def _constrained_rectangles(h, region, out, n_out):
    """Append the constrained EMS rectangles grown from each visible region's corner cells.

    A visible region is a 4-connected set of compressed cells of one height and one ``region`` label
    (the object on top, where known). Its corners are its lowest-x cell (ties to lowest y) and its
    lowest-y cell (ties to lowest x).
    """
    nx, ny = h.shape
    label = -np.ones((nx, ny), dtype=np.int64)
    queue = np.empty((nx * ny, 2), dtype=np.int64)
    for si in range(nx):
        for sj in range(ny):
            if label[si, sj] >= 0:
                continue
            z = h[si, sj]
            label[si, sj] = 1
            head, tail = 0, 1
            queue[0, 0], queue[0, 1] = si, sj
            bx_i, bx_j, by_i, by_j = si, sj, si, sj  # corner by x-then-y, corner by y-then-x
            while head < tail:
                a, b = queue[head, 0], queue[head, 1]
                head += 1
                if a < bx_i or (a == bx_i and b < bx_j):
                    bx_i, bx_j = a, b
                if b < by_j or (b == by_j and a < by_i):
                    by_i, by_j = a, b
                for da, db in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                    na, nb = a + da, b + db
                    if (0 <= na < nx and 0 <= nb < ny and label[na, nb] < 0 and h[na, nb] == z
                            and region[na, nb] == region[a, b]):
                        label[na, nb] = 1
                        queue[tail, 0], queue[tail, 1] = na, nb
                        tail += 1
            for ci, cj in ((bx_i, bx_j), (by_i, by_j)):
                for x_first in (True, False):
                    if n_out < out.shape[0]:
                        i1, j1 = _grow(h, ci, cj, z, x_first)
                        out[n_out, 0], out[n_out, 1], out[n_out, 2], out[n_out, 3] = ci, cj, i1, j1
                        out[n_out, 4] = z
                        n_out += 1
    return n_out


@numba.njit(cache=True)
def _ems_rectangles(h, region, constrained):
    """All EMS of a compressed map as cell bounds and bottom ``(K, 5)``, before deduplication."""
    nx, ny = h.shape
    out = np.empty((8 * nx * ny + 16, 5), dtype=np.int64)
    n = 0
    levels = np.unique(h)
    for z in levels:
        n = _maximal_rectangles(h <= z, h == z, z, out, n)
    if constrained:
        n = _constrained_rectangles(h, region, out, n)
    return out[:n]


def ems_from_compressed(c: CompressedHeightmap, height: int, constrained: bool = True) -> np.ndarray:
    """EMS of a compressed height map: ``(M, 6)`` int32 rows ``[cx, cy, cz, dx, dy, dz]``.

    Spaces with no room left (``cz == height``) are dropped; rows are unique and sorted by
    ``(cz, cx, cy, dx, dy)`` so the order is deterministic.
    """
    region = c.h if c.labels is None else c.labels
    rect = _ems_rectangles(c.h, region, constrained)
    cz = rect[:, 4]
    ems = np.stack([c.xs[rect[:, 0]], c.ys[rect[:, 1]], cz,
                    c.xs[rect[:, 2] + 1] - c.xs[rect[:, 0]], c.ys[rect[:, 3] + 1] - c.ys[rect[:, 1]],
                    height - cz], axis=1).astype(np.int32)
    ems = ems[ems[:, 5] > 0].astype(np.int64)
    # One sortable integer key a row (12 bits a field, containers up to 4095 units): unique + order.
    key = (ems[:, 2] << 48) | (ems[:, 0] << 36) | (ems[:, 1] << 24) | (ems[:, 3] << 12) | ems[:, 4]
    _, first = np.unique(key, return_index=True)
    return ems[first].astype(np.int32)


def compute_ems(h: np.ndarray, height: int, constrained: bool = True,
                labels: np.ndarray | None = None) -> np.ndarray:
    """EMS of a height map ``(L, W)``: original EMS, plus the constrained EMS when ``constrained``.

    ``labels`` ``(L, W)``, optional, names the object on top of each cell so that touching objects
    with level tops count as separate visible objects.
    """
    return ems_from_compressed(compress(h, labels), height, constrained)
