"""Where the rollout search's gain over argmax lies: its margin at each decision of an episode.

    .venv/bin/python tools/search_gain_by_step.py MODEL.pt --kind rand --count 30 --boxes 20 --seed 0 \
        --target single --k 4 --out FILE

Plays every instance with the rollout search of ``tapnet_policy.search`` and records, at each
decision, whether the search left the network's argmax and by how much the chosen rollout beat the
argmax rollout from the same state (its final C, or fewer containers first in the multi settings,
as the search ranks them). The margins are not additive (each is measured from the state the search
reached), but they say where the argmax goes wrong: a decision where the search seldom leaves it
is one the network already gets right. Decisions are counted per container, from its first
placement, because every container opening is a fresh empty space.

It lives in ``tools/`` because it is an analysis, not part of the packing cell.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np
import torch
from tqdm import tqdm

from tapnet_policy.env import EnvConfig, TapEnv
from tapnet_policy.instances import make_instances
from tapnet_policy.policy_io import load_policy
from tapnet_policy.search import scored_candidates
from tapnet_policy.settings import Target


def margins(scorer, env: TapEnv, k: int) -> list[dict]:
    """Play ``env`` to the end by the search; one record per decision."""
    out = []
    while not env.done:
        candidates, scores, best = scored_candidates(scorer, env, k)
        margin = (0.0, 0.0) if best == 0 else (scores[best][1] - scores[0][1], scores[0][0] - scores[best][0])
        out.append({"container": len(env.containers) - 1, "placement": len(env.containers[-1].placements),
                    "left_argmax": best > 0, "margin_C": margin[0], "margin_containers": margin[1]})
        env.step(*candidates[best])
    return out


def summarise(records: list[dict]) -> list[dict]:
    """Per placement index within a container: decisions, how often the search left argmax, mean margin."""
    rows = []
    for placement in sorted({r["placement"] for r in records}):
        at = [r for r in records if r["placement"] == placement]
        rows.append({"placement": placement, "decisions": len(at),
                     "left_argmax": sum(r["left_argmax"] for r in at),
                     "mean_margin_C": float(np.mean([r["margin_C"] for r in at])),
                     "containers_saved": int(sum(r["margin_containers"] for r in at))})
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("model")
    p.add_argument("--kind", default="rand")
    p.add_argument("--count", type=int, default=30)
    p.add_argument("--boxes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--target", default="single", choices=[t.value for t in Target])
    p.add_argument("--k", type=int, default=4)
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    scorer = load_policy(args.model)
    config = EnvConfig(target=Target(args.target))
    records, finals = [], []
    for instance in tqdm(make_instances(args.kind, args.count, args.boxes, args.seed), desc="instances"):
        env = TapEnv(config)
        env.reset(instance)
        records += [{"instance": instance.id, **r} for r in margins(scorer, env, args.k)]
        finals.append(env.metrics().C)
    rows = summarise(records)
    for r in rows:
        print(f"placement {r['placement']:2d}: {r['decisions']:4d} decisions, search left argmax in "
              f"{r['left_argmax']:3d}, mean margin C {r['mean_margin_C']:.4f}, containers saved {r['containers_saved']}")
    print(f"search C {np.mean(finals):.4f} over {len(finals)} instances")
    with open(args.out, "w") as f:
        json.dump({"args": vars(args), "by_placement": rows, "search_C": float(np.mean(finals)),
                   "decisions": records}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
