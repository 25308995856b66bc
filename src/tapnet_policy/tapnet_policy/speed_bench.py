"""``tapnet-speed-bench``: how long the environment takes to reset and to step, by instance size.

A step is everything the environment does between two decisions: place the box, update the height
map, support records and precedence, and compute the EMS and the validity mask. Policy time is
excluded (it is in ``tapnet-bench``'s ms_per_decision). The lowest-top heuristic drives the episodes.
Numba kernels are compiled and warmed before timing.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from tqdm import tqdm

from .baselines import LowestTop
from .env import EnvConfig, TapEnv
from .files import write_json
from .instances import make_instances
from .settings import Target


def time_env(target: Target, n_boxes: int, count: int, seed: int) -> dict:
    """Reset and step timings in milliseconds (median, p95, mean) over ``count`` RAND instances."""
    env, policy = TapEnv(EnvConfig(target=target)), LowestTop()
    resets, steps, ems = [], [], []
    for inst in make_instances("rand", count, n_boxes, seed):
        t0 = time.perf_counter()
        env.reset(inst)
        resets.append(time.perf_counter() - t0)
        while not env.done:
            pair = policy.select(env)
            t0 = time.perf_counter()
            env.step(*pair)
            steps.append(time.perf_counter() - t0)
            ems.append(len(env.observation.ems))
    stat = lambda v: {"median": float(np.median(v) * 1e3), "p95": float(np.percentile(v, 95) * 1e3),
                      "mean": float(np.mean(v) * 1e3)}
    return {"target": target.value, "boxes": n_boxes, "instances": count, "reset_ms": stat(resets),
            "step_ms": stat(steps), "steps": len(steps), "ems_mean": float(np.mean(ems))}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="tapnet-speed-bench", description=__doc__.split("\n")[0])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--count", type=int, default=20, help="instances per size")
    p.add_argument("--boxes", type=int, nargs="+", default=[20, 40, 60, 80, 100])
    p.add_argument("--targets", nargs="+", default=[t.value for t in Target])
    p.add_argument("--out", help="write the JSON here")
    args = p.parse_args(argv)
    time_env(Target.MULTI_ALL, 20, 2, args.seed + 1)  # compile and warm the kernels
    rows = [time_env(Target(t), n, args.count, args.seed)
            for t, n in tqdm([(t, n) for t in args.targets for n in args.boxes], desc="speed")]
    print(f"{'target':<12}{'boxes':>6}{'reset ms':>10}{'step ms':>9}{'step p95':>9}{'EMS':>6}")
    for r in rows:
        print(f"{r['target']:<12}{r['boxes']:>6}{r['reset_ms']['median']:>10.2f}"
              f"{r['step_ms']['median']:>9.3f}{r['step_ms']['p95']:>9.3f}{r['ems_mean']:>6.0f}")
    if args.out:
        write_json(args.out, {"seed": args.seed, "rows": rows})
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
