"""Which source boxes a camera above the source sees: the cell's view of a TAP instance.

The cell knows only the boxes its source camera has found, and those are the boxes whose top shows
from above; a box under others appears once they are picked off it. Its policy is asked with just
those boxes (:meth:`tapnet_policy.env.TapEnv.restore`), a few of the instance's at a time. Training
under that view (``EnvConfig(observation="seen")``) shows the network the states it meets there.
"""
from __future__ import annotations

import numpy as np

SEEN_SHARE = 0.1
"""Least share of a box's footprint that must show from above for the camera to find it; the
perception joins the pieces of a partly covered top (``tapnet_perception.split_tops``)."""


def seen_from_above(sizes, positions, alive, share: float = SEEN_SHARE) -> np.ndarray:
    """``(n,)`` bool: the alive boxes of which at least ``share`` of the footprint is the highest
    surface in top view.

    ``sizes`` and ``positions`` (``(n, 3)`` grid units) are the boxes as they lie in the source (an
    instance's ``sizes`` and ``positions``); ``alive (n,)`` marks those still there.
    """
    sizes, positions = np.asarray(sizes), np.asarray(positions)
    alive = np.asarray(alive, dtype=bool)
    extent = (positions[:, :2] + sizes[:, :2]).max(axis=0) if len(sizes) else (0, 0)
    owner = np.full(tuple(int(e) for e in extent), -1, dtype=np.int64)
    for i in sorted(np.flatnonzero(alive), key=lambda i: positions[i, 2] + sizes[i, 2]):
        (x, y), (dx, dy) = positions[i, :2], sizes[i, :2]
        owner[x:x + dx, y:y + dy] = i  # the higher top paints over the lower
    shown = np.bincount(owner[owner >= 0], minlength=len(sizes))
    return alive & (shown >= share * sizes[:, 0] * sizes[:, 1])
