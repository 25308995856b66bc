"""Which faces of a box the arm can take where it lies (``MotionPlanner.pick_failure``), over a grid of
places in the source area of the default cell: a lone box on the table, each face not looking down.

    .venv/bin/python tools/grasp_reach.py [--grid NX NY] [--size X Y Z] [--out F.json]

Prints, for each face direction (world +z, +-x, +-y), how many places let the arm take it and the commonest
reason where not; writes the same as JSON. It lives in ``tools/`` because it studies the cell's geometry
(where to put the arm, the tray and its walls), not a run of the cell.
"""
from __future__ import annotations

import argparse
import json
from collections import Counter, defaultdict

import numpy as np

from tapnet_motion.cell import CellLayout, translation
from tapnet_motion.planner import MotionPlanner, PlannerConfig, SceneBox

MARGIN_M = 0.01
"""How far the grid's outermost boxes stand from the source area's walls (m)."""


def face_name(normal: np.ndarray) -> str:
    """'+z', '-y', ... for a face's world normal (3,)."""
    i = int(np.argmax(np.abs(normal)))
    return ("+" if normal[i] > 0 else "-") + "xyz"[i]


def reach_table(grid: tuple[int, int], size_m: np.ndarray, cup_length_m: float = 0.30) -> dict:
    """Per face direction: places where the arm takes it, places tried, and the reasons it did not."""
    layout = CellLayout()
    planner = MotionPlanner(layout, PlannerConfig.for_tool(cup_length_m))
    (x0, y0), (x1, y1) = layout.source_min_xy, layout.source_max_xy
    half = size_m / 2 + MARGIN_M
    table: dict = defaultdict(lambda: {"taken": 0, "places": 0, "reasons": Counter()})
    for x in np.linspace(x0 + half[0], x1 - half[0], grid[0]):
        for y in np.linspace(y0 + half[1], y1 - half[1], grid[1]):
            box = SceneBox(0, translation(x, y, layout.table_top_z_m + size_m[2] / 2), size_m)
            for axis in range(3):
                for side in (1, -1):
                    normal = side * box.world_T_box[:3, axis]
                    if normal[2] < -0.5:
                        continue
                    failure = planner.pick_failure([box], 0, axis, side, np.asarray(layout.home_q))
                    row = table[face_name(normal)]
                    row["places"] += 1
                    row["taken"] += failure is None
                    if failure is not None:
                        row["reasons"][failure.reason.split(":")[0].split(" at ")[0]] += 1
    return {face: {"taken": row["taken"], "places": row["places"], "reasons": dict(row["reasons"].most_common())}
            for face, row in sorted(table.items())}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", type=int, nargs=2, default=(5, 4), metavar=("NX", "NY"))
    parser.add_argument("--size", type=float, nargs=3, default=(0.16, 0.20, 0.18), metavar=("X", "Y", "Z"))
    parser.add_argument("--out", help="JSON file to write")
    args = parser.parse_args(argv)
    table = reach_table(tuple(args.grid), np.asarray(args.size, float))
    for face, row in table.items():
        why = next(iter(row["reasons"]), "")
        print(f"{face}: {row['taken']} of {row['places']} places" + (f" (mostly: {why})" if why else ""))
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"grid": list(args.grid), "size_m": list(args.size), "faces": table}, f, indent=1)


if __name__ == "__main__":
    main()
