"""`tapnet-sim`: command line of the simulated cell.

    tapnet-sim scene --seed S --boxes N --out DIR [--generator rand] [--look color|cardboard] [--noise] [--layout]

drops N boxes from the benchmark generator (`tapnet_policy.generators.generate(kind, n, rng)`) casually
over the source area (or, with --layout, stacks them axis-aligned where the benchmark's
`tapnet_policy.generators.source_layout` puts them), lets them settle and writes DIR/source/, DIR/container/, DIR/ground_truth.json and
DIR/overview.png (see `export.py` for the formats).
"""
import argparse
import dataclasses
import importlib
import sys

import numpy as np

from tapnet_sim.cell import Cell
from tapnet_sim.config import DepthNoiseConfig, LookConfig, SimConfig
from tapnet_sim.export import write_scene_folder


def generate_sizes(kind: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) int box sizes in grid units from the benchmark's generator `kind` (imported only when used)."""
    generators = importlib.import_module("tapnet_policy.generators")
    return np.asarray(generators.generate(kind, n, rng), dtype=np.int64).reshape(n, 3)


def layout_corners(sizes_units: np.ndarray) -> np.ndarray:
    """(n, 3) int min corners in the source grid frame from the benchmark's source layout (imported when used)."""
    generators = importlib.import_module("tapnet_policy.generators")
    return np.asarray(generators.source_layout(sizes_units), dtype=np.int64).reshape(-1, 3)


def parse_args(argv) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="tapnet-sim", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    scene = commands.add_parser("scene", help="spawn, settle and render one scene to a folder")
    scene.add_argument("--seed", type=int, required=True, help="seeds box sizes, drop poses and depth noise")
    scene.add_argument("--boxes", type=int, required=True, help="number of source boxes")
    scene.add_argument("--out", required=True, help="output folder")
    scene.add_argument("--generator", default="rand", help="benchmark box generator (fix, rand, ppsg)")
    scene.add_argument("--look", choices=("color", "cardboard"), default="color", help="box appearance")
    scene.add_argument("--noise", action="store_true", help="add the default depth noise model")
    scene.add_argument("--layout", action="store_true",
                       help="stack the boxes axis-aligned in the benchmark's source layout instead of dropping them")
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    config = dataclasses.replace(SimConfig(), look=LookConfig(style=args.look),
                                 depth_noise=DepthNoiseConfig() if args.noise else None)
    rng = np.random.default_rng(args.seed)
    sizes = generate_sizes(args.generator, args.boxes, rng)
    with Cell(config) as cell:
        settle = (cell.scene.add_boxes_layout(sizes, layout_corners(sizes)) if args.layout
                  else cell.scene.add_boxes_stacked(sizes, rng))
        truth = write_scene_folder(args.out, cell, rng)
        print(f"{len(truth['boxes'])} boxes, settled={settle.settled} after {settle.sim_time_s:.2f} s simulated, "
              f"renderer={cell.renderer.name}, wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
