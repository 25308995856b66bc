"""How much of a placed box's surface would touch the container or other boxes (beyond the paper).

A box that rests snugly against walls and neighbours leaves no thin gaps that nothing can fill later,
which is what compactness is lost to. The contact area of a candidate placement, read off the
container's height map, measures that directly; the paper's network has to infer it from EMS
corners. It serves two uses: the Max-contact heuristic (:class:`tapnet_policy.baselines.MaxContact`)
and three pair features of the network (:mod:`tapnet_policy.features`).

For a box with footprint corner ``(x, y)``, extent ``(sx, sy, sz)``, resting at height ``z``:

- bottom contact: the footprint cells whose height is exactly ``z`` (the box sits on them);
- side contact: along each of the four sides, a container wall touches the whole side; else each
  neighbouring column of height ``h`` touches ``clip(min(h, z + sz) - z, 0, sz)`` of it. The height map
  only knows tops, so a neighbour that overhangs a gap counts as touching down to ``z``: an
  overestimate there, accepted because the height map is all the container state holds.

The counterpart of the bottom contact is the space the box would seal off beneath itself: the
volume between the footprint's cells and ``z`` (:func:`gap_volumes`). Contact says how much of the
footprint is supported, the gap how deep the unsupported part is: a box bridging a one-unit dip
and one bridging a deep well touch alike but waste very different volumes.
"""
from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def _side(column_heights, z, top):
    """Contact of one side with the neighbouring columns ``column_heights`` (grid-unit area)."""
    total = 0
    for h in column_heights:
        reach = min(h, top) - z
        if reach > 0:
            total += reach
    return total


@numba.njit(cache=True)
def contact_areas(heightmaps, container, x, y, z, extents):
    """Bottom and side contact areas (grid units squared) of ``P`` candidate placements.

    ``heightmaps (C, L, W)`` int of every container; per placement ``container (P,)``, footprint
    corner ``x (P,)``, ``y (P,)``, resting height ``z (P,)`` and ``extents (P, 3)``. Returns
    ``bottom (P,)`` and ``side (P,)`` int64.
    """
    n = len(x)
    bottom = np.zeros(n, dtype=np.int64)
    side = np.zeros(n, dtype=np.int64)
    length, width = heightmaps.shape[1], heightmaps.shape[2]
    for p in range(n):
        hm = heightmaps[container[p]]
        x0, y0, z0 = x[p], y[p], z[p]
        sx, sy, sz = extents[p, 0], extents[p, 1], extents[p, 2]
        top = z0 + sz
        count = 0
        for i in range(x0, x0 + sx):
            for j in range(y0, y0 + sy):
                if hm[i, j] == z0:
                    count += 1
        bottom[p] = count
        s = 0
        s += sy * sz if x0 == 0 else _side(hm[x0 - 1, y0:y0 + sy], z0, top)
        s += sy * sz if x0 + sx == length else _side(hm[x0 + sx, y0:y0 + sy], z0, top)
        s += sx * sz if y0 == 0 else _side(hm[x0:x0 + sx, y0 - 1], z0, top)
        s += sx * sz if y0 + sy == width else _side(hm[x0:x0 + sx, y0 + sy], z0, top)
        side[p] = s
    return bottom, side


@numba.njit(cache=True)
def gap_volumes(heightmaps, container, x, y, z, extents):
    """Volume (grid units cubed) sealed off under each of ``P`` candidate placements: the sum of
    ``z - h`` over the footprint's cells (arguments as :func:`contact_areas`)."""
    n = len(x)
    gap = np.zeros(n, dtype=np.int64)
    for p in range(n):
        hm = heightmaps[container[p]]
        total = 0
        for i in range(x[p], x[p] + extents[p, 0]):
            for j in range(y[p], y[p] + extents[p, 1]):
                total += z[p] - hm[i, j]
        gap[p] = total
    return gap


def placements(env, j: np.ndarray, k: np.ndarray) -> tuple:
    """The arguments of :func:`contact_areas` and :func:`gap_volumes` for the environment's pairs
    ``(j, k)``; build them once to run both."""
    obs = env.observation
    heightmaps = np.stack([c.heightmap for c in env.containers]).astype(np.int64)
    x, y = obs.footprint(j, k)
    return (heightmaps, obs.ems_container[k].astype(np.int64), x.astype(np.int64), y.astype(np.int64),
            obs.z_rest[j, k].astype(np.int64), np.ascontiguousarray(obs.state_sizes[j], dtype=np.int64))


def pair_contacts(env, j: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bottom and side contact areas of the environment's pairs ``(j, k)`` (valid ones: where the
    box would rest is only meaningful there)."""
    return contact_areas(*placements(env, j, k))

