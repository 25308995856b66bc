"""`tapnet-sim-bench`: wall-clock figures of the simulated cell (a benchmark command, not a timed test).

Prints and writes as JSON: the wall time to settle 20 casually dropped boxes (target <= 1 s) and to render
both RGBD cameras at 640x480 (target <= 150 ms together with EGL), with the renderer used. The render figure is
colour and depth, what a real RGBD camera gives and the sim node publishes; the same with the evaluation-only
segmentation mask is reported beside it. Renders of the two kinds alternate, so that load from other
processes falls on both alike. Box sizes are uniform integers in [10, 40] grid units (4-16 cm), so the figure
does not depend on the policy package.
"""
import argparse
import json
import os
import sys
import time

import numpy as np

from tapnet_sim.cell import CAMERA_NAMES, Cell

BOXES = 20
"""Boxes dropped for the settle figure."""
RENDER_REPEATS = 5
"""Renders of both cameras timed after one warm-up; the median is reported."""


def measure(seed: int) -> dict:
    """Settle and render timings of one seeded scene, seconds."""
    rng = np.random.default_rng(seed)
    with Cell() as cell:
        sizes = rng.integers(10, 41, (BOXES, 3))
        start = time.perf_counter()
        settle = cell.scene.add_boxes_stacked(sizes, rng)
        settle_wall = time.perf_counter() - start
        renders = {True: [], False: []}  # with segmentation -> seconds of both cameras
        for repeat in range(RENDER_REPEATS + 1):
            for segmentation in renders:
                start = time.perf_counter()
                for name in CAMERA_NAMES:
                    cell.cameras[name].capture(cell.scene.box_bodies, segmentation=segmentation)
                if repeat:  # the first round warms up
                    renders[segmentation].append(time.perf_counter() - start)
        return {"renderer": cell.renderer.name, "boxes": BOXES, "settle_wall_s": settle_wall,
                "settle_sim_s": settle.sim_time_s, "settled": settle.settled,
                "render_both_640x480_s": float(np.median(renders[False])), "render_samples_s": renders[False],
                "render_both_with_segmentation_s": float(np.median(renders[True])),
                "render_with_segmentation_samples_s": renders[True], "load_average": list(os.getloadavg())}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="tapnet-sim-bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0, help="seeds box sizes and drop poses")
    parser.add_argument("--out", default="sim_bench.json", help="JSON file written")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    figures = measure(args.seed)
    with open(args.out, "w") as f:
        json.dump(figures, f, indent=1)
    print(f"renderer {figures['renderer']}: settle {BOXES} boxes {figures['settle_wall_s']:.3f} s wall "
          f"({figures['settle_sim_s']:.2f} s simulated, settled={figures['settled']}); both cameras 640x480 "
          f"{1000 * figures['render_both_640x480_s']:.0f} ms (with segmentation "
          f"{1000 * figures['render_both_with_segmentation_s']:.0f} ms); load {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} cores; wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
