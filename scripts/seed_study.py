"""Differences between CNet variants over several training seeds, from `grip evaluate` runs.

Usage: .venv/bin/python scripts/seed_study.py --run EVAL_DIR/tables.json ROW=NAME ... [--run ...] \
       --against full --out study.md

Each ``--run`` is one evaluation (same test sequences, same settings) and maps its rows to model names
(``CNet=full no_ltc=no_ltc``): the run of another seed names its rows the same way. For every model
named in at least two runs, the per-sequence scores are averaged over its seeds
(``grip.evaluate.bootstrap.average_runs``); the table gives ``against`` - model for each, per seed and
seed-averaged, with paired bootstrap intervals over the test sequences.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

from grip.evaluate.bootstrap import average_runs, difference_table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", nargs="+", action="append", required=True, metavar="TABLES_JSON ROW=NAME")
    parser.add_argument("--against", required=True, help="the model every other is compared with (A of A - B)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    seeds: dict[str, list[list[dict]]] = defaultdict(list)
    for path, *mapping in args.run:
        per_sequence = json.loads(Path(path).read_text())["per_sequence"]
        for pair in mapping:
            row, name = pair.split("=", 1)
            seeds[name].append(per_sequence[row])
    if args.against not in seeds:
        raise SystemExit(f"--against {args.against!r} is not a named row of any run")
    table: dict[str, list[dict]] = {}
    pairs = []
    for name, runs in seeds.items():
        for k, run in enumerate(runs):
            table[f"{name} seed {k}"] = run
        table[f"{name} mean"] = average_runs(runs)
    for name, runs in seeds.items():
        if name == args.against:
            continue
        shared = min(len(runs), len(seeds[args.against]))
        for k in range(shared):
            pairs.append((f"{args.against} - {name}, seed {k}", f"{args.against} seed {k}", f"{name} seed {k}"))
        if shared > 1:
            pairs.append((f"{args.against} - {name}, mean of {shared} seeds", f"{args.against} mean", f"{name} mean"))
    text = [
        "# Seed study",
        "",
        "A - B, 95 % interval of a paired bootstrap over the test sequences.",
        "",
        difference_table(table, pairs),
        "",
    ]
    args.out.write_text("\n".join(text))
    print("\n".join(text))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
