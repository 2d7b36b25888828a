"""Run one benchmark: ``python -m bench <name> [--quick]``."""

from __future__ import annotations

import argparse
import importlib
import json
import sys

import grip  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch loads OpenMP)

BENCHMARKS = {
    "dag": "bench.dag",
    "fk": "bench.fk",
    "inference": "bench.inference",
    "physics": "bench.physics",
    "projection": "bench.projection",
    "quality": "bench.quality",
    "reliability": "bench.reliability",
    "retarget": "bench.retarget",
    "render": "bench.render",
    "sensors": "bench.sensors",
    "shards": "bench.shards",
    "startup": "bench.startup",
    "synth": "bench.synth",
    "upgrade": "bench.upgrade",
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench")
    parser.add_argument("name", choices=sorted(BENCHMARKS))
    parser.add_argument("--quick", action="store_true", help="a run of under a minute")
    args = parser.parse_args(argv)
    result = importlib.import_module(BENCHMARKS[args.name]).run(quick=args.quick)
    sys.stderr.write("\n")  # end any progress bar's line, so the JSON has its own last line
    sys.stderr.flush()
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
