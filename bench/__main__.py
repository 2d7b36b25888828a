"""Run one benchmark: ``python -m bench <name> [--quick]``."""

from __future__ import annotations

import argparse
import importlib
import json
import sys

BENCHMARKS = {"fk": "bench.fk"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench")
    parser.add_argument("name", choices=sorted(BENCHMARKS))
    parser.add_argument("--quick", action="store_true", help="a run of under a minute")
    args = parser.parse_args(argv)
    result = importlib.import_module(BENCHMARKS[args.name]).run(quick=args.quick)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
