"""Compactness with perceived boxes against compactness with the true boxes, on the same scenes.

    .venv/bin/python tools/perception_compactness.py BENCH.json [BENCH.json ...] --out FILE [--margin-mm M]

Reads ``tapnet-perception-bench`` JSONs. In each source scene a set of the boxes perception found (its
correct detections, each with the true box it matched) is packed by Greedy EMS into one empty
100 x 100 x 100 container (target *single*) twice:

* *true*: the true sizes in grid units and the precedence of the true poses;
* *perceived*: the perceived sizes plus ``--margin-mm`` on every extent, rounded up to whole units as
  the cell does (``tapnet_policy.decision.sizes_in_units``), and the precedence of the perceived poses.

Both are scored by true volumes: C = packed true volume / container volume. In the perceived run a
packed box counts only when the space planned for it holds the true box (each planned extent at least
the true extent of the axis it stands for); a box planned smaller would press into its neighbours and
counts as not packed (``too_small`` says how often). The issue's target: mean C perceived within 0.02 of
mean C true. The packing stops when no perceived box fits, as the cell does.

Two sets are scored: ``free_tops``, the boxes whose top the camera sees whole (what the cell can pick
and measure now; their X and Y were seen, Z may be estimated), and ``all``, every box found, partly
covered ones with their hidden extents as estimated. The second is harsher than the cell, which
perceives the source again after every pick and re-measures the held box; neither replays that loop.

It lives in ``tools/`` because it needs both sides: perception may not import the policy.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from tapnet_perception.oriented_precedence import extract_oriented_precedence
from tapnet_perception.perception_scoring import axis_map
from tapnet_policy.baselines import GreedyEMS
from tapnet_policy.decision import sizes_in_units
from tapnet_policy.env import EnvConfig, TapEnv

CONTAINER_UNITS = (100, 100, 100)
"""Inner size of the container both runs pack into (grid units), the benchmark's."""
SUBSETS = ("free_tops", "all")
"""The sets of found boxes that are packed (module docstring)."""


def pack(sizes_units: np.ndarray, sizes_m: np.ndarray, poses: np.ndarray, support_z: float) -> np.ndarray:
    """``(n,)`` bool: which boxes Greedy EMS packs into one empty container, precedence from the poses."""
    env = TapEnv(EnvConfig(container_size=CONTAINER_UNITS))
    env.restore(sizes_units, extract_oriented_precedence(sizes_m, poses, support_z), [[]])
    policy = GreedyEMS()
    while env.alive.any() and env.observation.valid.any():
        env.step(*policy.select(env))
    return ~env.alive


def scene_compactness(packing: dict, margin_m: float, subset: str) -> dict:
    """C with true and with perceived boxes for one scene's ``packing`` record of the bench.

    ``subset``: 'all' boxes found, or only those with a 'free_tops'.
    """
    mpu, support_z = packing["metres_per_unit"], packing["support_z"]
    keep = np.ones(len(packing["true_sizes_m"]), bool) if subset == "all" else np.asarray(packing["free_top"], bool)
    true_m = np.asarray(packing["true_sizes_m"], float).reshape(-1, 3)[keep]
    true_poses = np.asarray(packing["true_world_T_box"], float).reshape(-1, 4, 4)[keep]
    seen_m = np.asarray(packing["sizes_m"], float).reshape(-1, 3)[keep]
    poses = np.asarray(packing["world_T_box"], float).reshape(-1, 4, 4)[keep]
    volume = float(np.prod(CONTAINER_UNITS))
    if not len(true_m):
        return {"boxes": 0, "C_true": 0.0, "C_perceived": 0.0, "packed_true": 0, "packed_perceived": 0,
                "too_small": 0}
    true_units = np.rint(true_m / mpu).astype(np.int64)
    planned = sizes_in_units(seen_m + margin_m, mpu)
    holds = np.array([np.all(planned[k] >= true_units[k][axis_map(poses[k], true_poses[k])[0]])
                      for k in range(len(planned))])
    packed_true = pack(true_units, true_m, true_poses, support_z)
    packed_seen = pack(planned, seen_m + margin_m, poses, support_z)
    true_volumes = true_units.prod(axis=1)
    return {"boxes": len(true_m), "C_true": float(true_volumes[packed_true].sum() / volume),
            "C_perceived": float(true_volumes[packed_seen & holds].sum() / volume),
            "packed_true": int(packed_true.sum()), "packed_perceived": int(packed_seen.sum()),
            "too_small": int((packed_seen & ~holds).sum())}


def summarise(scenes: list[dict]) -> dict:
    """Mean C both ways, the mean difference with its standard error, and the share of close scenes."""
    c_true = np.array([s["C_true"] for s in scenes])
    c_seen = np.array([s["C_perceived"] for s in scenes])
    diff = c_seen - c_true
    return {"scenes": len(scenes), "C_true": float(c_true.mean()), "C_perceived": float(c_seen.mean()),
            "C_diff": float(diff.mean()),
            "C_diff_stderr": float(diff.std(ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else None,
            "scenes_within_0.02": float(np.mean(np.abs(diff) <= 0.02)),
            "too_small": int(sum(s["too_small"] for s in scenes)),
            "packed_true": int(sum(s["packed_true"] for s in scenes)),
            "packed_perceived": int(sum(s["packed_perceived"] for s in scenes))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="perception_compactness", description=__doc__.split("\n\n")[0])
    parser.add_argument("bench", nargs="+", help="tapnet-perception-bench JSON files")
    parser.add_argument("--out", required=True, help="JSON file to write")
    parser.add_argument("--margin-mm", type=float, default=0.0, help="added to every perceived extent (mm)")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    report = {"settings": vars(args), "files": {}}
    for path in args.bench:
        with open(path) as f:
            bench = json.load(f)
        report["files"][path] = {}
        for subset in SUBSETS:
            scenes = [dict(seed=s["seed"], **scene_compactness(s["packing"], args.margin_mm * 1e-3, subset))
                      for s in bench["source_scenes"]]
            report["files"][path][subset] = {"summary": summarise(scenes), "scenes": scenes}
            print(path, subset, json.dumps(report["files"][path][subset]["summary"]))
    with open(args.out, "w") as f:
        json.dump(report, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
