"""Copy trained CNet / RNet runs into grip/models/weights/ and write their model card.

Usage: .venv/bin/python scripts/ship_weights.py --cnet RUN_DIR --rnet RUN_DIR [--anet RUN_DIR]
       --data SYNTH_OUT [SYNTH_OUT ...] --synth-config CONFIG [CONFIG ...] [--tables EVAL_DIR/tables.json]
       [--refinement-tables EVAL_DIR/tables.json] [--seed-study STUDY.md] [--note TEXT ...]

Reads each run's model.safetensors (float16 when trained with half_weights), log.csv and
curves.png; the data's card.json when present, else counts from its sequence files.
``--tables``: a ``grip evaluate`` run of the shipped weights (its pooled rows, and the paired bootstrap
differences computed from its per-sequence results); ``--refinement-tables``: a later
``grip evaluate --refinement-only`` run whose perturbation and arm benchmarks replace those of ``--tables``
(the networks they refine changed since). ``--seed-study``: the markdown of ``scripts/seed_study.py``
(variants retrained with another seed), kept in the card. ``--ablation-tables``: an earlier evaluation with
``--variant`` rows (the ablations, when they were trained on other data than the shipped weights), kept as
its own section titled ``--ablation-title``.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import shutil
from pathlib import Path

import grip  # noqa: F401  (first: thread settings)
from grip.evaluate.bootstrap import difference_table
from grip.evaluate.tables import difference_pairs
from grip.models import read_header

WEIGHTS = Path(__file__).resolve().parents[1] / "grip" / "models" / "weights"
METRICS = {  # the validation metric early stopping watches: log column, meaning
    "cnet": ("val_vertex_mm", "vertex error (mm)"),
    "rnet": ("val_vertex_mm", "vertex error (mm)"),
    "anet": ("val_angle_deg", "arm joint angle error (deg)"),
}


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _log(run: Path) -> list[dict[str, float]]:
    with open(run / "log.csv") as handle:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]


def _source_summary(data: Path, synth_config: Path) -> dict:
    """One synth run: its config hash and per-split counts (its card.json, else read from its files)."""
    from grip.synth.config import load_config

    config = load_config(synth_config)
    card = data / "card.json"
    if card.is_file():
        saved = json.loads(card.read_text())
        return {
            "folder": data.name,
            **{k: saved[k] for k in ("sequences", "frames", "config_hash", "per_split", "generation_seconds")},
        }
    import h5py

    per_split = {}
    for split in ("train", "validation", "test"):
        files = sorted((data / "sequences" / split).glob("*.h5"))
        frames = 0
        for f in files:
            with h5py.File(f, "r") as h:
                frames += int(h.attrs["n_frames"])
        per_split[split] = {"sequences": len(files), "frames": frames}
    return {
        "folder": data.name,
        "config_hash": config.digest(),
        "per_split": per_split,
        "note": "no card.json: the run was stopped before its last group (counts read from the files)",
    }


def _data_summary(folders: list[Path], configs: list[Path]) -> dict:
    """The training data: each synth run (``folders[i]`` made by ``configs[i]``) and the per-split totals."""
    if len(folders) != len(configs):
        raise SystemExit(f"--data ({len(folders)}) and --synth-config ({len(configs)}) must pair up")
    sources = [_source_summary(d, c) for d, c in zip(folders, configs, strict=True)]
    totals = {
        split: {
            "sequences": sum(s["per_split"][split]["sequences"] for s in sources),
            "frames": sum(s["per_split"][split]["frames"] for s in sources),
        }
        for split in ("train", "validation", "test")
    }
    return {"sources": sources, "per_split": totals}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cnet", type=Path, required=True)
    parser.add_argument("--rnet", type=Path, required=True)
    parser.add_argument("--anet", type=Path, default=None)
    parser.add_argument("--data", type=Path, nargs="+", required=True, help="synth output folders")
    parser.add_argument("--synth-config", type=Path, nargs="+", required=True, help="their configs, in order")
    parser.add_argument("--tables", type=Path, default=None)
    parser.add_argument("--refinement-tables", type=Path, default=None)
    parser.add_argument("--seed-study", type=Path, default=None)
    parser.add_argument(
        "--ablation-tables",
        type=Path,
        default=None,
        help="an earlier `grip evaluate` run with --variant rows, kept as its own section",
    )
    parser.add_argument("--ablation-title", default="Ablations", help="that section's title (say what data)")
    parser.add_argument("--note", action="append", default=[], help="a known limitation, as a line of the card")
    args = parser.parse_args()
    WEIGHTS.mkdir(parents=True, exist_ok=True)
    card = {"data": _data_summary(args.data, args.synth_config), "networks": {}, "notes": args.note}
    runs = [("cnet", args.cnet), ("rnet", args.rnet)] + ([("anet", args.anet)] if args.anet else [])
    for kind, run in runs:
        target = WEIGHTS / f"{kind}.safetensors"
        shutil.copy(run / "model.safetensors", target)
        shutil.copy(run / "curves.png", WEIGHTS / f"{kind}_curves.png")
        log = _log(run)
        metric = METRICS[kind][0]
        best = min(log, key=lambda row: row[metric])
        header = read_header(target)
        card["networks"][kind] = {
            "file": target.name,
            "bytes": target.stat().st_size,
            "sha256": _sha256(target),
            "config": header.get("config"),
            "epochs": len(log),
            "training_seconds": round(sum(row["seconds"] for row in log), 1),
            "best_epoch": int(best["epoch"]),
            "best_val_metric": METRICS[kind][1],
            "best_val": round(best[metric], 3),
        }
    if args.tables is not None and args.tables.is_file():
        tables = json.loads(args.tables.read_text())  # the pooled rows; per-sequence results stay with the run
        card["test_tables"] = {k: v for k, v in tables.items() if k != "per_sequence"}
        pairs = difference_pairs(tables["rows"], tables.get("models") or {})
        card["test_tables"]["differences_md"] = difference_table(tables["per_sequence"], pairs) if pairs else ""
        if args.refinement_tables is not None:
            refinement = json.loads(args.refinement_tables.read_text())
            card["test_tables"] |= {"perturbation": refinement["perturbation"], "arms": refinement.get("arms")}
    if args.ablation_tables is not None:
        card["ablation_tables"] = _ablation_section(json.loads(args.ablation_tables.read_text()), args.ablation_title)
    if args.seed_study is not None:
        card["seed_study_md"] = args.seed_study.read_text().split("\n", 2)[2].strip()  # without its title
    (WEIGHTS / "card.json").write_text(json.dumps(card, indent=1))
    (WEIGHTS / "MODEL_CARD.md").write_text(_markdown(card))
    print(json.dumps({k: v["bytes"] for k, v in card["networks"].items()}))
    return 0


def physics_entry(tables: dict, diagnosis_md: str, description: str) -> dict:
    """The card's calibrated-physics entry: the pooled rows of a ``grip evaluate`` run with the calibrated
    protocol, the diagnosis table of ``scripts/physics_diagnosis.py`` and a description of the test data."""
    return {
        "rows": tables["rows"],
        "sequences": len(tables["sequences"]),
        "diagnosis_md": diagnosis_md.strip(),
        "description": description,
    }


def physics_section(entry: dict) -> list[str]:
    """Markdown lines of the calibrated-physics section."""
    from grip.evaluate.tables import main_table

    return [
        "## Physics, calibrated reading (`grip check-physics --protocol grip`)",
        "",
        entry["description"],
        "",
        main_table(entry["rows"]),
        "",
        "Why ground truth failed the old reading (`scripts/physics_diagnosis.py`; each failing frame gets the "
        "first cause that explains it):",
        "",
        entry["diagnosis_md"],
        "",
    ]


def _ablation_section(tables: dict, title: str) -> dict:
    """The variant rows of an earlier evaluation (with its own CNet and CNet+RNet rows to compare against)
    and their paired differences, as markdown."""
    from grip.evaluate.tables import main_table

    models = tables.get("models") or {}
    if len(models) < 2:
        raise SystemExit("--ablation-tables: the evaluation has no --variant rows")
    names = [n for n in ("CNet+RNet", *models) if n in tables["rows"]]
    pairs = [p for p in difference_pairs(tables["rows"], models) if p[1] == "CNet"]
    return {
        "title": title,
        "sequences": len(tables["sequences"]),
        "rows_md": main_table({n: tables["rows"][n] for n in names}),
        "differences_md": difference_table(tables["per_sequence"], pairs) if pairs else "",
    }


def _markdown(card: dict) -> str:
    data = card["data"]
    lines = [
        "# Default GRIP weights for the Anny body model",
        "",
        "CNet, RNet and ANet trained with `grip train` on synthetic data from `grip synth` "
        "(Anny subjects, pybullet_data objects; test objects never seen in training).",
        "",
        "## Data",
        "",
    ]
    for source in data["sources"]:
        splits = source["per_split"].items()
        counts = ", ".join(f"{s} {r['sequences']} sequences / {r['frames']} frames" for s, r in splits)
        lines.append(
            f"- `{source.get('folder', 'synth')}` (synth config hash `{source['config_hash']}`): {counts}. "
            + source.get("note", "")
        )
    lines += ["", "| split | sequences | frames |", "|---|---|---|"]
    for split, row in data["per_split"].items():
        lines.append(f"| {split} | {row['sequences']} | {row['frames']} |")
    lines += [
        "",
        "## Networks",
        "",
        "| network | file | MB | epochs | training s (this 2-core CPU) | best epoch | best validation metric |",
        "|---|---|---|---|---|---|---|",
    ]
    for kind, net in card["networks"].items():
        best = f"{net['best_val']} {net['best_val_metric']}"
        lines.append(
            f"| {kind} | {net['file']} | {net['bytes'] / 2**20:.1f} | {net['epochs']} | "
            f"{net['training_seconds']} | {net['best_epoch']} | {best} |"
        )
    total = sum(net["bytes"] for net in card["networks"].values()) / 2**20
    lines += [
        "",
        f"{total:.1f} MB in all. Vertex error: mean error of the 99 sampled hand vertices in the wrist "
        "frame (canonical hand). Arm angle error: geodesic angle of the denoised shoulder and elbow "
        "rotations. Curves: `<network>_curves.png`.",
        "",
    ]
    if card.get("notes"):
        lines += ["## Known limitations", "", *[f"- {note}" for note in card["notes"]], ""]
    if "test_tables" in card:
        from grip.evaluate.tables import main_table

        tables = card["test_tables"]
        lines += [
            "## Test split (`grip evaluate`)",
            "",
            f"{len(tables['sequences'])} test sequences (test objects only); per-hand cells right / left. "
            "Full tables with the ablations and the perturbation benchmark: `card.json` (`test_tables`).",
            "",
            main_table(tables["rows"]),
            "",
        ]
        if card.get("calibrated_physics"):
            lines += [
                "Physics columns of this table: the old reading (every third contact frame, rigid hands, world "
                "coordinates, no support, nothing else static); the calibrated reading is in its own section below.",
                "",
            ]
        if tables.get("differences_md"):
            lines += [
                "Paired differences (A - B, 95 % interval of a bootstrap over the test sequences; one "
                "training seed each: an interval that holds 0 cannot tell A and B apart):",
                "",
                tables["differences_md"],
                "",
            ]
        if tables.get("perturbation"):
            from grip.evaluate.tables import perturbation_table

            lines += [
                "Perturbation benchmark (before -> after refinement; pose noise refined by RNet, wrist "
                "translation noise by ANet):",
                "",
                perturbation_table(tables["perturbation"]),
                "",
            ]
        if tables.get("arms"):
            from grip.evaluate.arms import arm_table

            lines += [
                "Arm denoising on the test split (`grip evaluate --refinement-only`; noise drawn per frame; "
                "the input, ANet, a 5-frame moving average):",
                "",
                arm_table(tables["arms"]),
                "",
            ]
    if card.get("ablation_tables"):
        section = card["ablation_tables"]
        lines += [
            f"## {section['title']}",
            "",
            f"{section['sequences']} test sequences; per-hand cells right / left.",
            "",
            section["rows_md"],
            "",
            "Paired differences (A - B, 95 % bootstrap interval over the test sequences):",
            "",
            section["differences_md"],
            "",
        ]
    if card.get("calibrated_physics"):
        lines += physics_section(card["calibrated_physics"])
    if card.get("seed_study_md"):
        lines += [
            "## Seed study (`scripts/seed_study.py`)",
            "",
            "The variants retrained with a second seed (same data, schedule and epochs), both evaluated "
            "on the test split like the table above.",
            "",
            card["seed_study_md"],
            "",
        ]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
