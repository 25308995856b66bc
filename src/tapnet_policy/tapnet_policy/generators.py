"""Source-box generators of the TAP benchmark (paper sec. 4.1) and the source layout they are stacked in.

Units: integer grid units; the target container is 100 x 100 x 100. Every generator takes a
``numpy.random.Generator`` and returns ``(n, 3)`` int64 sizes along the boxes' local axes; the same
generator state always gives the same boxes.

* RAND: every dimension drawn independently from a truncated, discretised normal.
* FIX: every box drawn from a small set of box types.
* PPSG (perfect packing solution guaranteed): the container is guillotine-cut into the boxes, so
  packing them all back with compactness 1 is possible.
"""
from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

CONTAINER_SIZE = (100, 100, 100)
"""Target container extent (x, y, z) in grid units."""

SOURCE_AREA = (140, 140)
"""Footprint (x, y) in grid units of the area the source boxes are stacked in."""

RAND_MEAN, RAND_STD = 45.0, 11.5
"""Centre and spread, in grid units, of the normal RAND dimensions are drawn from."""

RAND_RANGE = (10, 80)
"""Inclusive range of a RAND dimension; draws outside it are redrawn."""

FIX_TYPES = 5
"""Box types ``N_f`` of a FIX instance."""


def rand_sizes(n: int, rng: np.random.Generator) -> np.ndarray:
    """RAND: ``(n, 3)`` int64, each dimension ``round(N(45, 11.5))`` redrawn until it lies in 10..80."""
    lo, hi = RAND_RANGE
    sizes = np.rint(rng.normal(RAND_MEAN, RAND_STD, size=(n, 3))).astype(np.int64)
    bad = (sizes < lo) | (sizes > hi)
    while bad.any():
        sizes[bad] = np.rint(rng.normal(RAND_MEAN, RAND_STD, size=int(bad.sum())))
        bad = (sizes < lo) | (sizes > hi)
    return sizes


def fix_sizes(n: int, rng: np.random.Generator, n_types: int = FIX_TYPES) -> np.ndarray:
    """FIX: ``(n, 3)`` int64, each box one of ``n_types`` types chosen uniformly.

    The types themselves are drawn from the RAND distribution afresh for every instance, so the set is
    fixed within an instance (boxes repeat, as on a production line) but not across the benchmark.
    """
    types = rand_sizes(n_types, rng)
    return types[rng.integers(n_types, size=n)]


def ppsg_sizes(n: int, rng: np.random.Generator, container=CONTAINER_SIZE, min_side: int = 10,
               max_side: int = 80) -> np.ndarray:
    """PPSG: guillotine-cut ``container`` into exactly ``n`` boxes with every side in min_side..max_side.

    Returns ``(n, 3)`` int64 in shuffled order; the volumes sum to the container's. In the spirit of
    Laterre et al. (2018): repeatedly pick a box (in proportion to its volume), an axis and a cut
    position, uniformly among the valid ones. Boxes that still have a side above ``max_side`` are split
    first, so no cut is spent elsewhere while the result is still invalid. A cut is valid when both
    parts can still be finished and it keeps two totals on either side of ``n``: the fewest boxes all
    pieces can end up as (a side L needs ``ceil(L / max_side)``) and the most (``floor(L / min_side)``).
    That makes exactly ``n`` reachable without backtracking: ``n - 1`` cuts.

    Raises ``ValueError`` when no guillotine cut of ``container`` gives ``n`` such boxes.
    """
    container = np.asarray(container, dtype=np.int64)
    fewest, most = _piece_counts(container[None], min_side, max_side)
    feasible = _cuttable(container[None], min_side, max_side)[0]
    if not (feasible and fewest[0] <= n <= most[0]):
        shape = "x".join(map(str, container))
        reach = f"between {fewest[0]} and {most[0]} boxes" if feasible else "no number of boxes"
        raise ValueError(f"ppsg_sizes: a {shape} container cuts into {reach} with sides in "
                         f"{min_side}..{max_side}, not n={n}")
    boxes = [container]
    while len(boxes) < n:
        box, (axis, at) = _choose_cut(np.array(boxes), n, rng, min_side, max_side)
        boxes[box:box + 1] = list(_split(boxes[box], axis, at))
    return np.array(boxes, dtype=np.int64)[rng.permutation(n)]


def _piece_counts(sizes: np.ndarray, min_side: int, max_side: int) -> tuple[np.ndarray, np.ndarray]:
    """Fewest and most guillotine pieces with sides in min_side..max_side: ``(k, 3)`` -> two ``(k,)``.

    Both are products over the axes, because a cut along one axis splits that axis's count between
    the two parts and leaves the other axes' counts untouched.
    """
    return (-(-sizes // max_side)).prod(axis=-1), (sizes // min_side).prod(axis=-1)


def _cuttable(sizes: np.ndarray, min_side: int, max_side: int) -> np.ndarray:
    """Whether every side of each box splits into pieces of min_side..max_side: ``(k, 3)`` -> ``(k,)``.

    A side L does iff its fewest pieces, ``ceil(L / max_side)``, are together no longer than L at
    ``min_side`` each; a box with a side that does not can never be finished.
    """
    return (sizes >= -(-sizes // max_side) * min_side).all(axis=-1)


def _split(size: np.ndarray, axis: int, at: int) -> np.ndarray:
    """The two parts ``(2, 3)`` of a box cut ``at`` grid units from its min face along ``axis``."""
    parts = np.array([size, size])
    parts[0, axis], parts[1, axis] = at, size[axis] - at
    return parts


def _choose_cut(sizes: np.ndarray, n: int, rng, min_side: int, max_side: int) -> tuple[int, tuple[int, int]]:
    """A random ``(box index, (axis, position))`` cut of one of the ``(k, 3)`` boxes ``sizes`` after which
    ``n`` boxes are still reachable (see ``ppsg_sizes``)."""
    fewest, most = _piece_counts(sizes, min_side, max_side)
    oversize = (sizes > max_side).any(axis=1)
    candidates = np.flatnonzero(oversize) if oversize.any() else np.arange(len(sizes))
    weights = sizes[candidates].prod(axis=1).astype(float)
    for box in rng.choice(candidates, size=len(candidates), replace=False, p=weights / weights.sum()):
        others = fewest.sum() - fewest[box], most.sum() - most[box]
        cuts = _valid_cuts(sizes[box], n, others, min_side, max_side)
        if cuts:
            return int(box), cuts[rng.integers(len(cuts))]
    raise ValueError(f"ppsg_sizes: no guillotine cut reaches n={n} from boxes {sizes.tolist()}")


def _valid_cuts(size: np.ndarray, n: int, others: tuple[int, int], min_side: int,
                max_side: int) -> list[tuple[int, int]]:
    """All ``(axis, position)`` cuts of box ``size`` whose parts are both cuttable and keep the fewest
    and most final boxes, together with the ``others`` = (fewest, most) of the remaining boxes, on
    either side of ``n``."""
    cuts = []
    for axis in range(3):
        at = np.arange(min_side, size[axis] - min_side + 1)
        first = np.repeat(size[None], len(at), axis=0)
        first[:, axis] = at
        second = first.copy()
        second[:, axis] = size[axis] - at
        f1, m1 = _piece_counts(first, min_side, max_side)
        f2, m2 = _piece_counts(second, min_side, max_side)
        ok = ((others[0] + f1 + f2 <= n) & (others[1] + m1 + m2 >= n)
              & _cuttable(first, min_side, max_side) & _cuttable(second, min_side, max_side))
        cuts += [(axis, int(a)) for a in at[ok]]
    return cuts


SUPPORT_FRACTION = 0.5
"""Least share of a box's footprint that must rest on the surface below in the source layout."""


def source_layout(sizes, area=SOURCE_AREA) -> np.ndarray:
    """Stack boxes, unrotated and in the given order, into the source area: ``(n, 3)`` int64 min corners.

    ``sizes``: ``(n, 3)`` extents along world x, y, z; ``area``: ``(x, y)`` footprint in grid units.
    Left-bottom first: each box goes to the lowest position where it stands, ties to the smallest x,
    then y. It stands when at least ``SUPPORT_FRACTION`` of its footprint rests on the surface below
    and the cell under its centre does too, so its centre of mass is over its contact area. A box
    that can stand nowhere goes where the largest share of its footprint is supported.
    Raises ``ValueError`` for a footprint larger than ``area``.
    """
    sizes = np.asarray(sizes, dtype=np.int64).reshape(-1, 3)
    heights = np.zeros(area, dtype=np.int64)  # (area x, area y) top surface height
    positions = np.zeros_like(sizes)
    for k, (dx, dy, dz) in enumerate(sizes):
        if dx > area[0] or dy > area[1]:
            raise ValueError(f"source_layout: box {k} footprint {dx}x{dy} exceeds the "
                             f"{area[0]}x{area[1]} source area")
        # rest[x, y]: the height a box with min corner (x, y) comes to rest at.
        rest = np.max(sliding_window_view(np.max(sliding_window_view(heights, dx, axis=0), axis=-1),
                                          dy, axis=1), axis=-1)
        support = np.zeros_like(rest)  # cells under the box at exactly its resting height
        for level in np.unique(rest):
            support = np.where(rest == level, _window_sums(heights == level, dx, dy), support)
        centre = heights[dx // 2:dx // 2 + rest.shape[0], dy // 2:dy // 2 + rest.shape[1]] == rest
        stands = centre & (support >= SUPPORT_FRACTION * dx * dy)
        candidates = stands if stands.any() else support == support.max()
        z = rest.min(where=candidates, initial=rest.max())
        x, y = np.argwhere(candidates & (rest == z))[0]
        positions[k] = x, y, z
        heights[x:x + dx, y:y + dy] = z + dz
    return positions


def _window_sums(cells: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """Count of true cells in every ``dx`` x ``dy`` window of ``cells``, from a summed-area table."""
    table = np.zeros((cells.shape[0] + 1, cells.shape[1] + 1), dtype=np.int64)
    table[1:, 1:] = cells.cumsum(axis=0).cumsum(axis=1)
    return table[dx:, dy:] - table[:-dx, dy:] - table[dx:, :-dy] + table[:-dx, :-dy]


GENERATORS = {"rand": rand_sizes, "fix": fix_sizes, "ppsg": ppsg_sizes}
"""Benchmark setting name -> size generator ``(n, rng) -> (n, 3)``."""


def generate(kind: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """``(n, 3)`` int64 box sizes of benchmark setting ``kind`` ("rand", "fix" or "ppsg")."""
    if kind not in GENERATORS:
        raise ValueError(f"unknown generator {kind!r}; expected one of {sorted(GENERATORS)}")
    return GENERATORS[kind](n, rng)
