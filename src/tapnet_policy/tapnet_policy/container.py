"""One target container: its height map, the boxes packed in it, and where a box may go next.

Grid units throughout; the container frame has its origin at the inner deepest-bottom-left corner.
A box goes to the deepest-bottom-left (DBL) corner of an EMS ``[cx, cy, cz, dx, dy, dz]``: its footprint
starts at ``(cx, cy)`` and it comes to rest on the highest cell under that footprint. With four
packing corners (the paper's Table 11 ablation) every EMS is offered four times, once per bottom
corner the box is pushed into (:func:`tapnet_policy.stability.footprint_corner`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tapnet_perception.ems import ems_from_compressed
from tapnet_perception.heightmap import compress, empty_heightmap

from .stability import SHRINK, SupportRecords, check_placement, contacts, footprint_cells, \
    placement_mask, record_placement, resting_height


PACKING_CORNERS = (1, 4)
"""How many bottom corners of an EMS a box may be packed into: the DBL corner alone, or all four."""


@dataclass(frozen=True)
class Placement:
    """A packed box: instance index ``box``, packing ``state``, min corner and extent in grid units."""

    box: int
    state: int
    position: tuple[int, int, int]
    extent: tuple[int, int, int]

    @property
    def volume(self) -> int:
        return self.extent[0] * self.extent[1] * self.extent[2]


class Container:
    """State of one container: height map, top-box slot map, placements and support records.

    ``size`` is ``(L, W, H)`` in grid units; ``n_boxes`` bounds how many boxes it can ever hold (the
    instance size). ``constrained`` adds the paper's constrained EMS to the original ones;
    ``corners`` (1 or 4) is how many packing corners each EMS is offered with.
    """

    def __init__(self, size=(100, 100, 100), n_boxes: int = 100, constrained: bool = True,
                 shrink: float = SHRINK, corners: int = 1):
        if corners not in PACKING_CORNERS:
            raise ValueError(f"packing corners must be one of {PACKING_CORNERS}, not {corners}")
        self.size = tuple(int(s) for s in size)
        self.constrained = constrained
        self.corners = corners
        self.shrink = shrink
        self.heightmap = empty_heightmap(self.size[0], self.size[1])
        self.slots = np.full(self.size[:2], -1, dtype=np.int32)
        self.placements: list[Placement] = []
        self.records = SupportRecords.empty(n_boxes)
        self._refresh()

    def _refresh(self) -> None:
        self._compressed = compress(self.heightmap, self.slots)
        ems = ems_from_compressed(self._compressed, self.size[2], self.constrained)
        self._ems = np.repeat(ems, self.corners, axis=0)
        self._corner = np.tile(np.arange(self.corners, dtype=np.int8), len(ems))

    @property
    def volume(self) -> int:
        return self.size[0] * self.size[1] * self.size[2]

    @property
    def packed_volume(self) -> int:
        return sum(p.volume for p in self.placements)

    @property
    def compactness(self) -> float:
        """Packed volume over container volume, the paper's C for one container."""
        return self.packed_volume / self.volume

    @property
    def ems(self) -> np.ndarray:
        """Candidate EMS ``(M, 6)`` int32 of the current state (each repeated once per packing corner)."""
        return self._ems

    @property
    def ems_corner(self) -> np.ndarray:
        """``(M,) int8``: the packing corner each candidate EMS is offered with."""
        return self._corner

    def evaluate(self, extents: np.ndarray, state_ok: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Which (oriented box, EMS) pairs are valid, and where each box would rest.

        ``extents (N, 3)`` oriented sizes, ``state_ok (N,)`` bool (accessible, still in the source).
        Returns ``valid (N, M)`` bool (fits in the EMS and under the lid, and stable) and
        ``z_rest (N, M)`` int32.
        """
        c = self._compressed
        return placement_mask(np.ascontiguousarray(extents, dtype=np.int64), state_ok,
                              self._ems.astype(np.int64), self._corner.astype(np.int64), self.size[2],
                              c.xs, c.ys, c.h, c.labels, c.x_cell, c.y_cell, self.shrink,
                              *self.records.arrays())

    def place(self, box: int, state: int, extent, x: int, y: int) -> Placement:
        """Put a box of ``extent`` with footprint corner ``(x, y)``; it rests where it lands.

        Raises ``ValueError`` when it leaves the container or would be unstable: callers are
        expected to choose only pairs that :meth:`evaluate` marked valid.
        """
        sx, sy, sz = (int(e) for e in extent)
        length, width, height = self.size
        if x < 0 or y < 0 or x + sx > length or y + sy > width:
            raise ValueError(f"box {box} footprint at ({x}, {y}) size ({sx}, {sy}) leaves the container")
        c = self._compressed
        i0, i1, j0, j1 = footprint_cells(c.x_cell, c.y_cell, x, y, sx, sy)
        z = int(resting_height(c.h, i0, i1, j0, j1))
        if z + sz > height:
            raise ValueError(f"box {box} would rise to {z + sz}, above the container's {height}")
        rects = np.empty((c.h.size, 4))
        labels = np.empty(c.h.size, dtype=np.int64)
        scratch = np.zeros(len(self.records.mass)), np.zeros((len(self.records.mass), 2))
        ok, _ = check_placement(c.xs, c.ys, c.h, c.labels, c.x_cell, c.y_cell, x, y, sx, sy, sz,
                                self.shrink, *self.records.arrays(), rects, labels, *scratch)
        if not ok:
            raise ValueError(f"box {box} at ({x}, {y}, {z}) would not be stable")
        k = contacts(c.xs, c.ys, c.h, c.labels, x, y, sx, sy, i0, i1, j0, j1, z, rects, labels)
        slot = len(self.placements)
        record_placement(self.records, slot, rects[:k], labels[:k], x, y, (sx, sy, sz), z, self.shrink)
        placement = Placement(box=int(box), state=int(state), position=(int(x), int(y), z),
                              extent=(sx, sy, sz))
        self.placements.append(placement)
        self.heightmap[x:x + sx, y:y + sy] = z + sz
        self.slots[x:x + sx, y:y + sy] = slot
        self._refresh()
        return placement
