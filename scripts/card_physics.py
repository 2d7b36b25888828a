"""Add the calibrated physics reading to the shipped model card (card.json and MODEL_CARD.md), weights untouched.

Usage: .venv/bin/python scripts/card_physics.py --tables EVAL_DIR/tables.json --diagnosis DIAG_DIR/diagnosis.md
       --description TEXT

``--tables``: a ``grip evaluate --protocol grip`` run of the shipped weights; ``--diagnosis``: the table
``scripts/physics_diagnosis.py`` wrote; ``--description``: what the test data was and how it was checked.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ship_weights import WEIGHTS, _markdown, physics_entry


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tables", type=Path, required=True)
    parser.add_argument("--diagnosis", type=Path, required=True)
    parser.add_argument("--description", required=True)
    args = parser.parse_args()
    card_path = WEIGHTS / "card.json"
    card = json.loads(card_path.read_text())
    tables = json.loads(args.tables.read_text())
    card["calibrated_physics"] = physics_entry(tables, args.diagnosis.read_text(), args.description)
    card_path.write_text(json.dumps(card, indent=1))
    (WEIGHTS / "MODEL_CARD.md").write_text(_markdown(card))
    return 0


if __name__ == "__main__":
    sys.exit(main())
