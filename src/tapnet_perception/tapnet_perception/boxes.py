"""Boxes and their six packing states (paper sec. 3.1, Fig. 3a).

Units: integer grid units of the packing core (the container is 100 x 100 x 100 by default). One box
has a size along its own local axes X, Y, Z. The robot grasps a box along one local axis and always
packs it into the container from the top, so the grasped axis becomes the vertical one; it may also
turn the box by 90 degrees about that axis. That gives six packing states per box,

    s = 2 * a + r,   a in {0, 1, 2} the local axis that ends up vertical, r in {0, 1} the 90-degree turn,

and the packing state of box i is indexed ``6 * i + s`` as in the paper.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_STATES = 6
"""Packing states per box."""

# For each vertical axis a: the two horizontal local axes in increasing order.
_HORIZONTAL_AXES = ((1, 2), (0, 2), (0, 1))


def vertical_axis(state: int) -> int:
    """The box's local axis (0 = X, 1 = Y, 2 = Z) that is vertical in packing state ``state``.

    It is also the axis the gripper approaches along, so it selects which access-block relation
    (XAB, YAB or ZAB) governs the state.
    """
    return state // 2


def is_turned(state: int) -> bool:
    """Whether packing state ``state`` turns the box 90 degrees about the vertical axis."""
    return state % 2 == 1


def oriented_size(size, state: int) -> tuple[int, int, int]:
    """Extent ``(dx, dy, dz)`` in the container frame of a box of local ``size`` in ``state``.

    This is ``b_{6i+s}`` of the paper: the smallest empty space that holds the box so oriented.
    """
    u, v, a = oriented_axes(state)
    return int(size[u]), int(size[v]), int(size[a])


def oriented_sizes(sizes: np.ndarray) -> np.ndarray:
    """All packing-state extents of ``n`` boxes: ``(n, 3)`` local sizes -> ``(6 n, 3)`` int64.

    Row ``6 i + s`` is ``oriented_size(sizes[i], s)``.
    """
    sizes = np.asarray(sizes, dtype=np.int64).reshape(-1, 3)
    order = np.array([oriented_axes(s) for s in range(N_STATES)])  # (6, 3) local axis per frame axis
    return sizes[:, order].reshape(-1, 3)


def oriented_axes(state: int) -> tuple[int, int, int]:
    """Which local axis lies along the container's x, y and z in ``state``."""
    a = vertical_axis(state)
    u, v = _HORIZONTAL_AXES[a]
    if is_turned(state):
        u, v = v, u
    return u, v, a


@dataclass(frozen=True)
class Box:
    """A source box: integer size along its local axes and an identifier that survives picking.

    ``size`` is in grid units (positive integers). ``uncertain`` marks local extents that perception
    could not see and estimated (they are re-measured after the pick).
    """

    id: int
    size: tuple[int, int, int]
    uncertain: tuple[bool, bool, bool] = (False, False, False)

    def __post_init__(self):
        if len(self.size) != 3 or any(int(s) != s or s <= 0 for s in self.size):
            raise ValueError(f"box {self.id}: size must be three positive integers, got {self.size}")

    @property
    def volume(self) -> int:
        """Volume in cubic grid units."""
        return int(self.size[0]) * int(self.size[1]) * int(self.size[2])
