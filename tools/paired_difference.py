"""Paired difference of two benchmark runs on the same instances: how much B packs over A.

    .venv/bin/python tools/paired_difference.py A.json B.json [A2.json B2.json ...] [--key C] [--out FILE]

Two ``tapnet-bench`` result files over the same instances (same ids, in any order), or two
``tapnet-cell-bench`` policy summaries over the same seeded episodes, give one difference
``B - A`` per instance or episode. Further pairs (cell runs of other ``--seed`` values, say) pool
their differences with the first: an episode is named by its run's seed and its index. Its mean and standard error are much tighter than the two
runs' own standard errors suggest, because most of an instance's C comes from its boxes, not from
the policy; the shares of instances where B is higher and lower say whether a mean gain is broad
or carried by a few instances. Ablation pairs and option comparisons in the README quote it.

It lives in ``tools/`` because it is an analysis of benchmark files, not part of the packing cell.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def rows(doc: dict) -> dict:
    """Instance or episode name -> its row, of a ``tapnet-bench`` document or a cell summary."""
    if "instances" in doc:
        return {r["id"]: r for r in doc["instances"]}
    if "episodes" in doc:
        return {f"seed {doc.get('seed')} episode {r['episode']}": r for r in doc["episodes"]}
    raise ValueError("neither a tapnet-bench result (no 'instances') nor a cell summary (no 'episodes')")


def pooled(docs: list[dict]) -> dict:
    """The rows of several documents of one side; ``ValueError`` if two name the same instance."""
    out: dict = {}
    for doc in docs:
        these = rows(doc)
        twice = sorted(set(out) & set(these))
        if twice:
            raise ValueError(f"{twice[0]!r} is in two runs of one side; pool runs of other instances")
        out.update(these)
    return out


def paired_difference(a, b, key: str = "C") -> dict:
    """``B - A`` of ``key`` over the instances of two benchmark documents (or two lists of them,
    pooled); ``ValueError`` if their instances differ or an instance lacks the key."""
    values = []
    for side in (a, b):
        values.append({i: r.get(key) for i, r in pooled(side if isinstance(side, list) else [side]).items()})
    if set(values[0]) != set(values[1]):
        only = sorted(set(values[0]) ^ set(values[1]))
        raise ValueError(f"the runs cover different instances (e.g. {only[:3]}); compare runs on the same ones")
    ids = sorted(values[0])
    missing = [i for i in ids if values[0][i] is None or values[1][i] is None]
    if missing:
        raise ValueError(f"instance {missing[0]!r} has no {key!r} in one of the runs")
    d = np.array([values[1][i] - values[0][i] for i in ids], dtype=float)
    return {"key": key, "instances": len(d), "mean": float(d.mean()),
            "stderr": float(d.std(ddof=1) / np.sqrt(len(d))) if len(d) > 1 else 0.0,
            "higher": float((d > 0).mean()), "lower": float((d < 0).mean())}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("files", nargs="+", metavar="A B", help="pairs of result JSONs, the baseline first")
    p.add_argument("--key", default="C", help="per-instance field to compare (C, N_t, delta_N_t)")
    p.add_argument("--out", help="write the result JSON here")
    args = p.parse_args(argv)
    if len(args.files) % 2:
        p.error(f"give result files in pairs, baseline first; got {len(args.files)}")
    try:
        docs = []
        for path in args.files:
            with open(path, encoding="utf-8") as f:
                docs.append(json.load(f))
        result = paired_difference(docs[0::2], docs[1::2], key=args.key)
    except (OSError, ValueError, KeyError) as e:
        print(f"paired_difference: error: {e}", file=sys.stderr)
        return 2
    print(f"{args.key}: B - A = {result['mean']:+.4f} ± {result['stderr']:.4f} over {result['instances']} "
          f"instances; B higher on {100 * result['higher']:.0f} %, lower on {100 * result['lower']:.0f} %")
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
