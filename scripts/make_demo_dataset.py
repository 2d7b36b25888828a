"""Make the shipped demo dataset (data/demo/, generic format) from the synth engine.

Usage: .venv/bin/python scripts/make_demo_dataset.py [--synth-out results/synth_demo] [--out data/demo]

1. ``grip synth config/synth/demo.yaml`` into ``--synth-out`` (resumes a finished run);
2. ``write_generic_dataset``: one ``.npz`` per written sequence plus the meshes, into ``--out``;
3. every shipped file read back through the generic adapter and checked again with the engine's
   own gates (``grip.synth.gates.check_sequence``); a file that fails them stops the script.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import grip  # first: thread settings

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "synth" / "demo.yaml"


def main() -> int:
    from grip.data.adapters import get_adapter
    from grip.data.demo_dataset import write_generic_dataset
    from grip.synth.config import load_config
    from grip.synth.engine import generate
    from grip.synth.gates import check_sequence

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--synth-out", type=Path, default=ROOT / "results" / "synth_demo")
    parser.add_argument("--out", type=Path, default=ROOT / "data" / "demo")
    args = parser.parse_args()
    config = load_config(CONFIG)
    card = generate(config, args.synth_out)
    if card["failed_sequences"]:
        print(f"not written: {json.dumps(card['failed_sequences'], indent=1)}")
    shutil.rmtree(args.out, ignore_errors=True)
    made_with = (
        f"`grip synth config/synth/demo.yaml` (seed {config.seed}, config hash `{config.digest()}`, grip "
        f"{grip.__version__}), then `scripts/make_demo_dataset.py` (grip.data.demo_dataset.write_generic_dataset)"
    )
    write_generic_dataset(args.synth_out, args.out, made_with)
    adapter = get_adapter("generic")
    for entry in adapter.list_sequences(args.out):
        seq = adapter.read(entry)
        reading = check_sequence(seq, seq.object_mesh)
        print(
            f"{entry.id}: {seq.n_frames} frames, split {entry.split}, depth {reading.depth_mm:.2f} mm, volume "
            f"{reading.volume_cm3:.3f} cm^3, rule {reading.rule_passed}/{reading.carried_checked}, hold "
            f"{reading.carried_held}/{reading.carried_checked} {'ok' if reading.ok else reading.failures}"
        )
        if not reading.ok:
            return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
