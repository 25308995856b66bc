"""Precedence graph of an axis-aligned source layout (paper sec. 3.1, Fig. 3b-c).

Units: integer grid units, z up, a box's position is its min corner. In an axis-aligned layout a box's
local axes X, Y, Z are the world axes, so "local axis a" and "world axis a" coincide here.

Two kinds of directed edge, both stored "from the blocker j to the blocked box i":

* MB (movement block): j is at least partly on top of i, so i cannot move before j is gone.
* XAB / YAB / ZAB (access block): j stops the gripper from reaching one face of i along i's local
  X / Y / Z axis. Each edge records which of the two faces (side 0 = the negative face, side 1 = the
  positive face) it blocks, because the gripper needs only one of the two.

Row i of the arrays is the paper's ``P_i = [P^M_i, P^XA_i, P^YA_i, P^ZA_i]``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np


GRIPPER_WIDTH = 10
"""Default clearance in grid units that the gripper needs in front of a face to reach it."""

AB_KINDS = ("XAB", "YAB", "ZAB")
"""Edge kind of an access block along local axis 0, 1, 2."""

_FLOOR_AXIS, _FLOOR_SIDE = 2, 0  # the bottom face: negative side of the vertical axis


@dataclass(frozen=True)
class Precedence:
    """All precedence edges of ``n`` source boxes, before any is picked.

    ``mb[i, j]``: ``(n, n)`` bool, an MB edge from j to i (j's bottom is at or above i's top and their
    top-view projections overlap with positive area).

    ``ab[i, axis, side, j]``: ``(n, 3, 2, n)`` bool, an access-block edge from j to i on face ``side``
    of i's local ``axis``. ``ab[i, 2, 0, i]`` is the self-edge of a box on the floor, whose bottom no
    gripper can reach.
    """

    mb: np.ndarray
    ab: np.ndarray

    @property
    def n(self) -> int:
        """Number of boxes."""
        return self.mb.shape[0]


class Edge(NamedTuple):
    """One precedence edge from ``src`` (the blocker) to ``dst`` (the blocked box).

    ``kind`` is "MB", "XAB", "YAB" or "ZAB"; ``side`` is the blocked face (0 negative, 1 positive) of
    an access block and ``None`` for MB.
    """

    kind: str
    src: int
    dst: int
    side: int | None


def extract_precedence(sizes, positions, gripper_width: int = GRIPPER_WIDTH) -> Precedence:
    """Precedence edges among ``n`` axis-aligned boxes.

    ``sizes``: ``(n, 3)`` int, extents along world x, y, z as placed; ``positions``: ``(n, 3)`` int,
    min corners; ``gripper_width``: grid units.

    Face ``side`` of axis ``a`` of box i is blocked by j when j overlaps, with positive volume, the
    access volume in front of that face: the face rectangle extruded outward by ``gripper_width``
    along ``a``. That slab is the clearance the gripper's fingers need to close on the face; a box
    farther away than ``gripper_width`` leaves the face reachable. A box on the floor (z = 0) gets the
    self-edge on its bottom face, as in the paper.
    """
    sizes = np.asarray(sizes, dtype=np.int64).reshape(-1, 3)
    lo = np.asarray(positions, dtype=np.int64).reshape(-1, 3)
    if lo.shape != sizes.shape:
        raise ValueError(f"sizes {sizes.shape} and positions {lo.shape} must both be (n, 3)")
    if gripper_width <= 0:
        raise ValueError(f"gripper_width must be positive, got {gripper_width}")
    hi = lo + sizes

    overlap = np.minimum(hi[:, None], hi[None]) - np.maximum(lo[:, None], lo[None]) > 0  # (n, n, 3)
    mb = overlap[..., 0] & overlap[..., 1] & (lo[None, :, 2] >= hi[:, None, 2])

    # The access volume of a face spans the box itself across `axis`, so j reaches it iff j overlaps i
    # across the two other axes and overlaps the slab [face - g, face) or [face, face + g) along `axis`.
    across = overlap[..., [[1, 2], [0, 2], [0, 1]]].all(axis=-1)  # (n, n, 3): overlap off each axis
    slab_lo = np.stack([lo - gripper_width, hi], axis=-1)  # (n, 3, 2)
    slab_hi = np.stack([lo, hi + gripper_width], axis=-1)
    along = (np.minimum(slab_hi[..., None], hi.T[None, :, None]) -
             np.maximum(slab_lo[..., None], lo.T[None, :, None])) > 0  # (n, 3, 2, n)
    ab = along & across.transpose(0, 2, 1)[:, :, None]
    on_floor = np.flatnonzero(lo[:, 2] == 0)
    ab[on_floor, _FLOOR_AXIS, _FLOOR_SIDE, on_floor] = True
    return Precedence(mb=mb, ab=ab)


def _alive_blockers(prec: Precedence, alive) -> tuple[np.ndarray, np.ndarray]:
    """The edges whose blocker is still in the source: ``mb (n, n)`` and ``ab (n, 3, 2, n)`` bool.

    Picking a box removes its edges, so masking the blocker columns by ``alive`` is all it takes; the
    floor self-edge of box i lives in column i and disappears with it.
    """
    alive = np.asarray(alive, dtype=bool)
    return prec.mb & alive, prec.ab & alive


@numba.njit(cache=True)
def _blocker_counts(mb, ab, alive):
    """Per box: alive MB blockers ``(n,)`` and alive AB blockers of each face ``(n, 3, 2)``."""
    n = mb.shape[0]
    moves = np.zeros(n, dtype=np.int64)
    faces = np.zeros((n, 3, 2), dtype=np.int64)
    for i in range(n):
        for j in range(n):
            if not alive[j]:
                continue
            if mb[i, j]:
                moves[i] += 1
            for a in range(3):
                for s in range(2):
                    if ab[i, a, s, j]:
                        faces[i, a, s] += 1
    return moves, faces


def accessible_axes(prec: Precedence, alive) -> np.ndarray:
    """Which boxes the gripper can pick along which local axis: ``(n, 3)`` bool.

    ``alive``: ``(n,)`` bool, the boxes still in the source. Box i can be picked along axis a iff no
    alive box has an MB edge to it and at least one face of axis a has no AB edge from an alive box
    (paper sec. 3.1). Picking a box removes its edges: only alive blockers count. Boxes no longer
    alive are never accessible.
    """
    return source_state(prec, alive)[0]


def source_state(prec: Precedence, alive) -> tuple[np.ndarray, np.ndarray]:
    """:func:`accessible_axes` and :func:`state_precedence` together, counting the blockers once.

    The environment needs both after every pick; this is its hot path.
    """
    alive = np.asarray(alive, dtype=bool)
    moves, faces = _blocker_counts(prec.mb, prec.ab, alive)
    access = (alive & (moves == 0))[:, None] & (faces == 0).any(axis=-1)
    return access, _state_rows(prec.mb, prec.ab, alive, faces)


@numba.njit(cache=True)
def _state_rows(mb, ab, alive, faces):
    """Numba core of :func:`state_precedence`."""
    n = mb.shape[0]
    p = np.zeros((n * 6, 2, n), dtype=np.float32)
    for i in range(n):
        chosen = np.zeros((3, n), dtype=np.float32)
        for a in range(3):
            if faces[i, a, 0] == 0 or faces[i, a, 1] == 0:
                continue  # a free face: nothing stands between these states and the gripper
            cost0 = faces[i, a, 0] + (n + 1) * ab[i, a, 0, i]
            cost1 = faces[i, a, 1] + (n + 1) * ab[i, a, 1, i]
            side = 1 if cost1 < cost0 else 0
            for j in range(n):
                if alive[j] and ab[i, a, side, j]:
                    chosen[a, j] = 1.0
        for s in range(6):
            for j in range(n):
                if alive[j] and mb[i, j]:
                    p[6 * i + s, 0, j] = 1.0
                p[6 * i + s, 1, j] = chosen[s // 2, j]
    return p


def state_precedence(prec: Precedence, alive) -> np.ndarray:
    """Packing-state precedence ``p_{6i+s} = [P^M_i, P^{sA}_i]``: ``(6 n, 2, n)`` float32.

    Row ``[6 i + s, 0]`` is the MB row of box i; row ``[6 i + s, 1]`` the AB row of axis
    ``vertical_axis(s)``. The paper stores one AB row per axis but a state needs only one free face of
    that axis, so the row says what stands between the state and the gripper:

    * all zeros when either face of the axis is free;
    * otherwise the blockers of the face that is easier to free: a face holding the floor self-edge
      can never be freed, so it is chosen only if both faces hold one; else the face with fewer
      blockers; ties go to side 0.

    Columns of boxes that are no longer alive are zero.
    """
    return source_state(prec, alive)[1]


def edges(prec: Precedence, alive) -> list[Edge]:
    """The edges among alive boxes, for building graph messages: MB edges first, then access blocks.

    Within a kind they are sorted by blocked box, then (for access blocks) axis and side, then blocker.
    """
    alive = np.asarray(alive, dtype=bool)
    mb, ab = _alive_blockers(prec, alive)
    mb = mb & alive[:, None]
    ab = ab & alive[:, None, None, None]
    out = [Edge("MB", int(j), int(i), None) for i, j in zip(*np.nonzero(mb))]
    out += [Edge(AB_KINDS[a], int(j), int(i), int(s)) for i, a, s, j in zip(*np.nonzero(ab))]
    return out
