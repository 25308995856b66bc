"""The container camera's check of the cell's placements: is every box the cell believes packed where it
was put?

The policy packs into a model of each container replayed from the cell's placements, not into what the
container camera sees, so a box that never arrived (the vacuum let go, the arm took something else), that
toppled after release, or that the next pick knocked out, leaves the model wrong from then on. After each
placement the cell compares the perceived height map with the model: a placement is *seen* when most of
its footprint is at least as high as its top (a box on top of it only makes it higher). Grid units
throughout; a placement is ``(container, pick, state, corner, extent)`` as the cell records it.

On the fifteenth session's cell bags (``tools/container_check_agreement.py``), a tolerance of 3 units and
half the footprint flagged no placement whose box truly lay in its slot (0 of 3794 such checks), and 33 of
the 73 checks whose box did not (arm cell, 6 episodes a policy: 18 of 38 with TAP-Net++, 5 of 18 with Greedy
EMS; teleported cell, 20 episodes: 10 of 17 with Greedy EMS, all of TAP-Net++'s 1595 boxes in their slots).
A box out of its slot passes when something at least as high took its place.
"""
from __future__ import annotations

import numpy as np

SEEN_TOLERANCE_UNITS = 3
"""A footprint cell shows a placement's top when the camera sees it at most this far below (grid units):
the container height map is within one unit on 99 % of its cells, and a box at rest sits a unit or two
off its planned slot."""
SEEN_FRACTION = 0.5
"""A placement is seen when at least this share of its footprint shows its top: a box on its neighbour's
edge hides a strip of it from the camera, a box gone leaves none."""


def unseen_placements(records, container: int, heightmap: np.ndarray,
                      tolerance: int = SEEN_TOLERANCE_UNITS, fraction: float = SEEN_FRACTION) -> list[int]:
    """Pick indices of ``container``'s placements in ``records`` whose top the ``heightmap`` (L, W) of that
    container does not show over ``fraction`` of the placement's footprint."""
    heightmap = np.asarray(heightmap)
    unseen = []
    for index, pick, _, corner, extent in records:
        if index != container:
            continue
        (x, y, z), (dx, dy, dz) = (tuple(int(v) for v in corner), tuple(int(v) for v in extent))
        footprint = heightmap[x:x + dx, y:y + dy]
        if footprint.size == 0 or np.mean(footprint >= z + dz - tolerance) < fraction:
            unseen.append(int(pick))
    return unseen
