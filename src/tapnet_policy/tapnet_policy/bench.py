"""``tapnet-bench``: the TAP benchmark (paper sec. 4) for one policy, source setting and target setting.

Prints C, N_t, delta N_t (mean +- standard error), boxes packed and milliseconds per decision, and
writes them as JSON::

    {"summary": {"C": {"mean", "sem"}, "N_t": {...}, "delta_N_t": {...}, "packed": {...},
                 "ms_per_decision": {...}},
     "instances": [{"id", "C", "N_t", "delta_N_t", "packed"}, ...], "config": {...}}

With four packing corners (``--packing-corners 4``) it adds ``"corner_share"``: the share of
placements in each bottom corner of their EMS (DBL, far x, far y, far x and y; see
:meth:`tapnet_policy.env.Observation.corner_used`).

A decision is the policy's choice plus the environment step that prepares the next one (EMS,
precedence and validity masks), so network and heuristic timings compare like with like.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np
import torch
from tqdm import tqdm

from .container import PACKING_CORNERS
from .env import OBSERVATIONS, EnvConfig, TapEnv
from .files import write_json
from .instances import InstanceError, InstanceFile, load_instances, make_instances
from .policies import make_policy, packing_corners_of
from .render import render_containers
from .settings import Target


def mean_sem(values) -> dict:
    """Mean and standard error of the mean (``None`` for no values or a ``None`` metric)."""
    v = np.array([x for x in values if x is not None], dtype=float)
    if len(v) == 0:
        return {"mean": None, "sem": None}
    sem = float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else 0.0
    return {"mean": float(v.mean()), "sem": sem}


def run_benchmark(instances, policy, config: EnvConfig, render_dir=None, progress=True) -> dict:
    """Run ``policy`` on every instance; returns the result document (see the module docstring).

    Decisions run on one torch thread, as the timing targets are stated: the networks are small,
    and on a shared 2-core machine a second intra-op thread mostly waits for the other core (the
    policy node measured a p95 of 750 ms with two threads under load against 10 ms with one).
    """
    torch.set_num_threads(1)
    env = TapEnv(config)
    rows, decision_ms, corners = [], [], np.zeros(4, dtype=int)
    for inst in tqdm(instances, desc=f"{policy.name} {config.target.value}", disable=not progress,
                     unit="inst"):
        env.reset(inst)
        while not env.done:
            obs = env.observation
            t0 = time.perf_counter()
            pair = policy.select(env)
            env.step(*pair)
            decision_ms.append(1e3 * (time.perf_counter() - t0))
            if config.packing_corners > 1:
                corners[obs.corner_used(*pair)] += 1
        m = env.metrics()
        rows.append({"id": inst.id, "C": m.C, "N_t": m.N_t, "delta_N_t": m.delta_N_t,
                     "packed": m.packed, "boxes": m.total})
        if render_dir is not None:
            render_containers(env.placements, config.container_size,
                              os.path.join(render_dir, f"{inst.id}.png"),
                              f"{inst.id} · {policy.name} · {config.target.value}")
    summary = {key: mean_sem(r[key] for r in rows) for key in ("C", "N_t", "delta_N_t", "packed")}
    summary["ms_per_decision"] = mean_sem(decision_ms)
    doc = {"summary": summary, "instances": rows}
    if config.packing_corners > 1:
        doc["corner_share"] = (corners / max(1, corners.sum())).tolist()
    return doc


def format_table(doc: dict) -> str:
    """The summary as a small text table."""
    lines = [f"{'metric':<16}{'mean':>10}{'sem':>10}"]
    for key, stat in doc["summary"].items():
        if stat["mean"] is None:
            lines.append(f"{key:<16}{'-':>10}{'-':>10}")
        else:
            lines.append(f"{key:<16}{stat['mean']:>10.4f}{stat['sem']:>10.4f}")
    return "\n".join(lines)


def _parse_args(argv):
    p = argparse.ArgumentParser(prog="tapnet-bench", description=__doc__.split("\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--instances", help="instance file (tapnet.instances/v1)")
    src.add_argument("--generate", choices=["rand", "fix", "ppsg"], help="generate instances")
    p.add_argument("--set", help="set name inside --instances (default: the only set)")
    p.add_argument("--count", type=int, default=100, help="instances to generate")
    p.add_argument("--boxes", type=int, default=20, help="boxes per generated instance")
    p.add_argument("--seed", type=int, default=0, help="seed of generation and of random policies")
    p.add_argument("--target", choices=[t.value for t in Target], default="single")
    p.add_argument("--policy", default="greedy-ems", help="NAME[:ARTIFACT]")
    p.add_argument("--source-kind", choices=["rand", "fix", "ppsg"],
                   help="source setting of --instances, for a policy chosen by setting (plain tapnet++)")
    p.add_argument("--container", type=int, nargs=3, metavar=("L", "W", "H"),
                   help="container size for generated instances (default 100 100 100)")
    p.add_argument("--no-constrained-ems", action="store_true", help="original EMS only (ablation)")
    p.add_argument("--packing-corners", type=int, choices=PACKING_CORNERS, default=1,
                   help="bottom corners of an EMS a box may go to: 1 (DBL) or 4 (ablation)")
    p.add_argument("--observation", choices=OBSERVATIONS, default="full",
                   help="source boxes a policy knows of: every box, or those seen from above (the cell's view)")
    p.add_argument("--out", help="write the result JSON here")
    p.add_argument("--render", metavar="DIR", help="write a PNG of each packed instance here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p.parse_args(argv)


def _instances(args) -> tuple[list, tuple[int, int, int], int]:
    if args.generate:
        size = tuple(args.container or (100, 100, 100))
        return make_instances(args.generate, args.count, args.boxes, args.seed), size, 10
    doc: InstanceFile = load_instances(args.instances)
    if args.set is None and len(doc.sets) != 1:
        raise InstanceError(f"{args.instances}: holds sets {sorted(doc.sets)}; choose one with --set")
    name = args.set or next(iter(doc.sets))
    if name not in doc.sets:
        raise InstanceError(f"{args.instances}: no set {name!r}; it holds {sorted(doc.sets)}")
    return doc.sets[name], tuple(doc.container_size), doc.gripper_width


def main(argv=None) -> int:
    args = _parse_args(argv)
    try:
        instances, size, gripper = _instances(args)
        policy = make_policy(args.policy, args.seed, target=Target(args.target),
                             source=args.generate or args.source_kind)
        trained = packing_corners_of(policy)
        if trained != args.packing_corners and trained != 1:
            raise ValueError(f"policy {args.policy!r} was trained with {trained} packing corner(s); "
                             f"run it with --packing-corners {trained}")
        config = EnvConfig(container_size=size, target=Target(args.target), gripper_width=gripper,
                           constrained_ems=not args.no_constrained_ems,
                           packing_corners=args.packing_corners, observation=args.observation)
        if args.render:
            os.makedirs(args.render, exist_ok=True)
        doc = run_benchmark(instances, policy, config, args.render, progress=not args.quiet)
    except (InstanceError, ValueError, OSError) as e:
        print(f"tapnet-bench: error: {e}", file=sys.stderr)
        return 2
    doc["config"] = {"policy": args.policy, "target": args.target, "container_size": list(size),
                     "instances": args.instances or f"generate {args.generate} x{args.count} "
                     f"n={args.boxes} seed={args.seed}", "set": args.set,
                     "constrained_ems": not args.no_constrained_ems,
                     "packing_corners": args.packing_corners, "observation": args.observation}
    print(format_table(doc))
    if "corner_share" in doc:
        print("placements by packing corner (DBL, far x, far y, far x and y): "
              + ", ".join(f"{100 * share:.0f} %" for share in doc["corner_share"]))
    if args.out:
        write_json(args.out, doc)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
