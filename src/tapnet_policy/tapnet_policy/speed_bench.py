"""``tapnet-speed-bench``: how long the environment takes to reset and to step, by instance size.

A step is everything the environment does between two decisions: place the box, update the height
map, support records and precedence, and compute the EMS and the validity mask. Policy time is
excluded (it is in ``tapnet-bench``'s ms_per_decision). The lowest-top heuristic drives the episodes.
``ems_ms`` times EMS generation alone (original + constrained, from the raw 100 x 100 height map) on
the container each step filled. Numba kernels are compiled and warmed before timing.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from tqdm import tqdm

from tapnet_perception.ems import compute_ems

from .baselines import LowestTop
from .env import EnvConfig, TapEnv
from .files import write_json
from .instances import make_instances
from .settings import Target


def time_env(target: Target, n_boxes: int, count: int, seed: int) -> dict:
    """Reset and step timings in milliseconds (median, p95, mean) over ``count`` RAND instances."""
    env, policy = TapEnv(EnvConfig(target=target)), LowestTop()
    resets, steps, ems, ems_times = [], [], [], []
    for inst in make_instances("rand", count, n_boxes, seed):
        t0 = time.perf_counter()
        env.reset(inst)
        resets.append(time.perf_counter() - t0)
        while not env.done:
            pair = policy.select(env)
            t0 = time.perf_counter()
            _, _, _, info = env.step(*pair)
            steps.append(time.perf_counter() - t0)
            ems.append(len(env.observation.ems))
            filled = env.containers[info["placed_in"]]
            t0 = time.perf_counter()
            compute_ems(filled.heightmap, filled.size[2])
            ems_times.append(time.perf_counter() - t0)
    stat = lambda v: {"median": float(np.median(v) * 1e3), "p95": float(np.percentile(v, 95) * 1e3),
                      "mean": float(np.mean(v) * 1e3)}
    return {"target": target.value, "boxes": n_boxes, "instances": count, "reset_ms": stat(resets),
            "step_ms": stat(steps), "ems_ms": stat(ems_times), "steps": len(steps),
            "ems_mean": float(np.mean(ems))}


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
    print("| target | boxes | reset ms | step ms (median) | step ms (p95) | EMS ms (median) | EMS count |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['target']} | {r['boxes']} | {r['reset_ms']['median']:.2f} | "
              f"{r['step_ms']['median']:.3f} | {r['step_ms']['p95']:.3f} | "
              f"{r['ems_ms']['median']:.3f} | {r['ems_mean']:.0f} |")
    if args.out:
        write_json(args.out, {"seed": args.seed, "rows": rows})
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
