"""``tapnet-bench-table``: the benchmark over every source and target setting, as one Markdown table.

Sources FIX and RAND use 20 boxes and PPSG 10, as in the paper (sec. 4.2). Every policy sees the
same generated instances. Writes the table and the per-setting summaries (JSON).
"""
from __future__ import annotations

import argparse
import sys

from .bench import run_benchmark
from .env import EnvConfig
from .files import atomic_write_text, write_json
from .instances import make_instances
from .policies import make_policy
from .settings import Target

SOURCE_BOXES = {"fix": 20, "rand": 20, "ppsg": 10}


def _cell(stat, digits=3) -> str:
    return "–" if stat["mean"] is None else f"{stat['mean']:.{digits}f} ± {stat['sem']:.{digits}f}"


def bench_table(policies: list[str], count: int, seed: int) -> tuple[str, list[dict]]:
    """Run every (source, target, policy); returns the Markdown table and the result rows."""
    rows = []
    for source, boxes in SOURCE_BOXES.items():
        instances = make_instances(source, count, boxes, seed)
        for target in Target:
            for spec in policies:
                policy = make_policy(spec, seed, target=target, source=source)
                doc = run_benchmark(instances, policy, EnvConfig(target=target), progress=True)
                rows.append({"source": source, "target": target.value, "policy": spec,
                             "boxes": boxes, "instances": count, "summary": doc["summary"]})
    lines = ["| source | target | policy | C | N_t | ΔN_t | ms / decision |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        s = r["summary"]
        lines.append(f"| {r['source'].upper()} ({r['boxes']}) | {r['target']} | {r['policy']} | "
                     f"{_cell(s['C'])} | {_cell(s['N_t'], 2)} | {_cell(s['delta_N_t'], 2)} | "
                     f"{s['ms_per_decision']['mean']:.2f} |")
    return "\n".join(lines), rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="tapnet-bench-table", description=__doc__.split("\n")[0])
    p.add_argument("--policies", nargs="+", default=["greedy-ems"])
    p.add_argument("--count", type=int, default=200, help="instances per source setting")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="JSON of all rows")
    p.add_argument("--markdown", help="write the table here too")
    args = p.parse_args(argv)
    try:
        table, rows = bench_table(args.policies, args.count, args.seed)
    except ValueError as e:
        print(f"tapnet-bench-table: error: {e}", file=sys.stderr)
        return 2
    print(table)
    if args.out:
        write_json(args.out, {"seed": args.seed, "count": args.count, "rows": rows})
    if args.markdown:
        atomic_write_text(args.markdown, table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
