"""The one conversion between the packing core's integer grid units and the robot world's metres.

The benchmark's container is 100 x 100 x 100 units; at the default 4 mm a unit that is a 0.4 m cube. Every
module of the simulator that turns a grid size or grid position into metres goes through `GridScale`.
"""
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GridScale:
    """Metres per grid unit, applied the same on all three axes."""

    metres_per_unit: float = 0.004
    """Edge length of one grid unit in metres (4 mm: the 100-unit container is 0.4 m a side)."""

    def to_m(self, units) -> np.ndarray:
        """Grid units (any shape, int or float) to metres, float64 of the same shape."""
        return np.asarray(units, dtype=np.float64) * self.metres_per_unit

    def to_units(self, metres) -> np.ndarray:
        """Metres (any shape) to grid units, float64 of the same shape (not rounded: the caller decides)."""
        return np.asarray(metres, dtype=np.float64) / self.metres_per_unit
