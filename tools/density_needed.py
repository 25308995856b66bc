"""What container density a multi-container target asks for: the best ΔN_t and C when no container can be
packed denser than ``d``.

    .venv/bin/python tools/density_needed.py RUN.json [RUN.json ...] [--densities 0.7 0.75 0.8 0.85] [--out FILE]

Each run is a ``tapnet-bench`` result (``instances``) or a cell summary (``tapnet-cell``, ``tapnet-cell-bench``:
``episodes``) of a multi setting. With every box packed, ``C * N_t`` is the source volume ``V`` in containers
(``C`` is the mean fill of the used containers), so the run says each instance's ``V`` whatever policy made
it. If no container holds more than ``d``, an instance needs at least ``ceil(V / d)`` containers:
``ΔN_t >= ceil(V / d) - ceil(V)`` and ``C <= V / ceil(V / d)``. So a target on ΔN_t says how dense the
containers must get; the bound is in the policy's favour, since real boxes rarely fill every container but
the last to ``d``. Instances with boxes left unpacked are skipped (and counted).

It lives in ``tools/`` because it is an analysis of result files, not part of the packing cell.
"""
from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from tapnet_policy.files import write_json


def source_volumes(doc: dict) -> tuple[np.ndarray, int]:
    """Each fully packed instance's source volume in containers, and how many were skipped as not packed."""
    rows = doc.get("instances", doc.get("episodes"))
    if rows is None:
        raise ValueError("neither a benchmark result (instances) nor a cell summary (episodes)")
    if any(r.get("delta_N_t") is None for r in rows):
        raise ValueError("a single-container run: ΔN_t means nothing there")
    full = [r for r in rows if r["packed"] == r.get("boxes", r.get("total"))]
    return np.array([r["C"] * r["N_t"] for r in full], dtype=float), len(rows) - len(full)


def at_density(volumes: np.ndarray, d: float) -> dict:
    """The best mean ΔN_t and C of ``volumes`` when no container holds more than ``d``."""
    if not 0 < d <= 1:
        raise ValueError(f"density {d} is not in (0, 1]")
    # A hair below each integer so that float error in C * N_t does not add a container.
    needed = np.array([math.ceil(v / d - 1e-9) for v in volumes])
    bound = np.array([math.ceil(v - 1e-9) for v in volumes])
    return {"density": d, "delta_N_t": float((needed - bound).mean()), "C": float((volumes / needed).mean())}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", help="tapnet-bench result or cell summary JSON files (pooled)")
    p.add_argument("--densities", nargs="+", type=float, default=[0.70, 0.75, 0.80, 0.85, 0.90])
    p.add_argument("--out", help="write the result JSON here")
    args = p.parse_args(argv)
    try:
        volumes, skipped = [], 0
        for path in args.runs:
            with open(path, encoding="utf-8") as f:
                v, s = source_volumes(json.load(f))
            volumes.append(v)
            skipped += s
        volumes = np.concatenate(volumes)
        if not len(volumes):
            raise ValueError("no instance packed every box")
        rows = [at_density(volumes, d) for d in args.densities]
    except (OSError, ValueError, KeyError) as e:
        print(f"density_needed: error: {e}", file=sys.stderr)
        return 2
    quartiles = np.quantile(volumes, [0.25, 0.75])
    print(f"{len(volumes)} instances ({skipped} not fully packed, skipped); source volume in containers: "
          f"median {np.median(volumes):.2f}, quartiles {quartiles[0]:.2f}-{quartiles[1]:.2f}")
    for r in rows:
        print(f"no container fuller than {r['density']:.2f}: delta_N_t >= {r['delta_N_t']:.3f}, C <= {r['C']:.3f}")
    if args.out:
        write_json(args.out, {"instances": len(volumes), "skipped": skipped, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
