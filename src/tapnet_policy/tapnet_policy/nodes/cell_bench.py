"""Cell benchmark (issue 7): the same seeded episodes in the simulated cell under each of several policies.

    tapnet-cell-bench --episodes 20 --seed 0 --policies tapnet++ greedy-ems --out DIR [--perception rgbd]
                      [--motion teleport] [--boxes 20] [--target multi-last]

Each policy gets its own ``tapnet-cell`` run (a fresh node graph, in the one loopback-only namespace this
command enters) under ``DIR/<policy>/`` with its bag, PNGs and ``summary.json``. Episode ``k`` drops the same
boxes in the same way for every policy (the scene seed is ``seed``, ``k``), so the policies are compared
on the same scenes. ``DIR/summary.json`` holds, per policy, the mean and standard error over episodes of
``C``, ``N_t``, ``delta_N_t`` and the boxes packed, how many episodes ended stuck, and the policy's decision
milliseconds over every placement (in the cell a search's rollouts pack only the boxes in view); the table is printed
in Markdown too. Perception defaults to the RGBD pipeline (perceived boxes, the issue's "full pipeline");
motion to teleport, since a planned sim pick costs about 5 s of wall time here, some 100 s an episode
(the motion benchmark measures execution on its own).
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np

from . import launch_cell, loopback

METRICS = ("C", "N_t", "delta_N_t", "packed")


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="tapnet-cell-bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--policies", nargs="+", default=["tapnet++", "greedy-ems"],
                        help="tapnet_policy.policies.make_policy specs")
    parser.add_argument("--out", required=True, help="output folder: one sub-folder a policy, summary.json")
    parser.add_argument("--boxes", type=int, default=20)
    parser.add_argument("--target", choices=("single", "multi-all", "multi-last"), default="multi-last")
    parser.add_argument("--perception", choices=("rgbd", "truth"), default="rgbd")
    parser.add_argument("--motion", choices=("plan", "teleport"), default="teleport")
    parser.add_argument("--measure-held", action=argparse.BooleanOptionalAction, default=True,
                        help="re-measure a picked box with an uncertain extent before placing it")
    parser.add_argument("--measure-free", action=argparse.BooleanOptionalAction, default=True,
                        help="with --measure-held, also measure every free box with an uncertain extent before deciding")
    parser.add_argument("--timeout", type=float, default=7200.0, help="per policy, seconds")
    return parser.parse_args(argv)


def folder_name(spec: str) -> str:
    """A policy spec as a folder name (``tapnet++-search:models/m.pt@3`` -> ``tapnet++-search_models_m.pt_3``)."""
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", spec)


def mean_sem(values: list[float]) -> dict | None:
    """``{"mean", "sem", "n"}`` of the numbers in ``values`` (None entries skipped); None when there are none."""
    numbers = np.asarray([v for v in values if v is not None], float)
    if not len(numbers):
        return None
    sem = float(numbers.std(ddof=1) / np.sqrt(len(numbers))) if len(numbers) > 1 else 0.0
    return {"mean": round(float(numbers.mean()), 4), "sem": round(sem, 4), "n": int(len(numbers))}


def policy_summary(run: dict) -> dict:
    """Mean ± sem of each metric over a ``tapnet-cell`` summary's episodes, and the stuck episodes."""
    episodes = run["episodes"]
    out = {name: mean_sem([e.get(name) for e in episodes]) for name in METRICS}
    out.update(episodes=len(episodes), stuck=sum(e["status"] != "done" for e in episodes),
               crashes=sum(run.get("crashes", {}).values()), wall_s=run.get("wall_s"),
               decision_ms=run.get("decision_ms"))
    return out


def table(summary: dict) -> str:
    """Markdown table of ``summary["policies"]``."""
    def cell(stat):
        return "–" if stat is None else f"{stat['mean']:.3f} ± {stat['sem']:.3f}"
    def ms(stat):
        return "–" if stat is None else f"{stat['p50']:.1f} / {stat['p95']:.1f}"
    lines = ["| policy | C | N_t | ΔN_t | packed | episodes (stuck) | decision ms p50 / p95 |",
             "|---|---|---|---|---|---|---|"]
    for spec, s in summary["policies"].items():
        lines.append(f"| {spec} | {cell(s['C'])} | {cell(s['N_t'])} | {cell(s['delta_N_t'])} | "
                     f"{cell(s['packed'])} | {s['episodes']} ({s['stuck']}) | {ms(s.get('decision_ms'))} |")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {"modes": {"perception": args.perception, "motion": args.motion, "measure_held": args.measure_held,
                         "measure_free": args.measure_free, "target": args.target,
                         "boxes": args.boxes, "episodes": args.episodes, "seed": args.seed}, "policies": {}}
    code = 0
    for spec in args.policies:
        folder = out / folder_name(spec)
        cell_args = launch_cell.parse_args(
            ["--episodes", str(args.episodes), "--seed", str(args.seed), "--boxes", str(args.boxes),
             "--target", args.target, "--policy", spec, "--perception", args.perception, "--motion", args.motion,
             "--no-bag-images", "--timeout", str(args.timeout), "--out", str(folder),
             "--measure-held" if args.measure_held else "--no-measure-held",
             "--measure-free" if args.measure_free else "--no-measure-free"])
        code |= launch_cell.run(cell_args)
        summary["policies"][spec] = policy_summary(json.loads((folder / "summary.json").read_text()))
        (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(table(summary))
    print(f"wrote {out / 'summary.json'}")
    return code


def main(argv=None) -> int:
    launch_cell.stoppable_by_sigint()
    loopback.enter()
    return run(parse_args(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    sys.exit(main())
