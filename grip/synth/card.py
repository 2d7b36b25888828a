"""The synthetic dataset's card: counts, splits, gate statistics, physics of carried frames (``card.json``,
``card.md``)."""

from __future__ import annotations

import json
import os
from collections import Counter
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from grip.synth.config import SynthConfig, object_entries, splits
from grip.synth.grasp_types import grasp_type
from grip.synth.library import GATE_COUNTS
from grip.synth.worker import SequenceResult


def _summary(values: list[float]) -> dict[str, float]:
    if not values:
        return {"count": 0}
    a = np.asarray(values, dtype=np.float64)
    return {
        "count": len(a),
        "mean": float(a.mean()),
        "median": float(np.median(a)),
        "p90": float(np.percentile(a, 90)),
        "max": float(a.max()),
    }


def dataset_card(
    config: SynthConfig,
    results: list[SequenceResult],
    stats: dict[str, dict],
    object_errors: dict[str, str],
    seconds: float,
    examples: dict[str, dict[str, list[dict]]] | None = None,
    resumed: list[str] | None = None,
) -> dict:
    """Counts, splits, gate statistics, physics of carried frames, timing, seed and config hash; ``examples``
    section -> kind -> its contact sheets (``grip.synth.examples.write_examples``); ``resumed`` the sequence ids
    a resumed run found done (not counted in its frames per second)."""
    examples, resumed = examples or {}, set(resumed or ())
    ok = [r for r in results if r.ok]
    gates: dict[str, Any] = Counter()
    volumes, depths, fingers = [], [], []
    for s in stats.values():
        for key in GATE_COUNTS:
            gates[key] += s.get(key, 0)
        volumes += s.get("volume_cm3", [])
        depths += s.get("depth_mm", [])
        fingers += s.get("fingers", [])
    checked = sum(r.carried_checked for r in ok)
    held = sum(r.carried_held for r in ok)
    rule = sum(r.rule_passed for r in ok)
    frames = sum(r.frames for r in ok)
    generated = sum(r.frames for r in ok if r.sequence_id not in resumed)  # by this run
    split = splits(config)
    objects_used = sorted({r.object_id for r in ok})
    return {
        "name": config.name,
        "generator": "grip.synth",
        "seed": config.seed,
        "config_hash": config.digest(),
        "config": json.loads(json.dumps(asdict(config), default=str)),
        "generation_seconds": round(seconds, 2),
        "frames_per_second_generated": round(generated / seconds, 2) if seconds > 0 else None,
        "resumed_sequences": len(resumed),
        "sequences": len(ok),
        "frames": frames,
        "failed_sequences": {r.sequence_id: r.error for r in results if not r.ok},
        "unusable_objects": object_errors,
        "per_split": {
            s: {
                "sequences": sum(r.split == s for r in ok),
                "frames": sum(r.frames for r in ok if r.split == s),
                "objects": sorted(o for o, v in split.items() if v == s),
            }
            for s in ("train", "validation", "test")
        },
        "objects_used": objects_used,
        "per_object": per_object(config, results, stats),
        "hands": dict(Counter("+".join(r.sides) for r in ok)),
        "grasp_types": grasp_types(config, results, examples.get("grasp_types", {}), stats),
        "finger_adjustments": finger_adjustments(results, examples.get("finger_adjustments", {})),
        "use_motions": use_motions(results, examples.get("use_motions", {})),
        "gates": {
            **gates,
            # candidates through every gate they have: the 1 s hold, or for a touch the contact gate
            "acceptance_rate": (gates["passed_hold"] + gates["touches"]) / gates["candidates"]
            if gates["candidates"]
            else None,
            "accepted_volume_cm3": _summary(volumes),
            "accepted_depth_mm": _summary(depths),
            "accepted_fingers_in_contact": _summary(fingers),
            "contact_ok_share": gates["passed_contact"] / gates["passed_volume"] if gates["passed_volume"] else None,
        },
        "written_gates": written_gates(config, results),
        "carried_physics": {
            "checked_frames": checked,
            "held_frames": held,
            "hold_share": held / checked if checked else None,
            "rule_passed_frames": rule,
            "rule_share": rule / checked if checked else None,
            "failed_frames": {r.sequence_id: r.failed_frames for r in ok if r.failed_frames},
        },
        "moved_without_contact_frames": sum(r.moved_without_contact for r in ok),
        "sequences_list": [asdict(r) for r in results],
    }


def per_object(config: SynthConfig, results: list[SequenceResult], stats: dict[str, dict]) -> dict[str, dict]:
    """object id -> planned and written sequences, grasp candidates, those past the contact gate (hands), past
    the 5-step rule and accepted (grasp sets: a touch is accepted without physics), so a new object shows where
    its grasps stop; and for an own mesh its label and whether it is carried with both hands."""
    entries = object_entries(config)
    out = {}
    for object_id in sorted({r.object_id for r in results}):
        entry, gate = entries.get(object_id), stats.get(object_id, {})
        row = {
            "planned": sum(r.object_id == object_id for r in results),
            "written": sum(r.ok and r.object_id == object_id for r in results),
            "candidates": gate.get("candidates", 0),
            "past_contact": gate.get("passed_contact", 0),
            "past_rule": gate.get("passed_rule", 0),
            "accepted": gate.get("passed_hold", 0) + gate.get("touches", 0),
        }
        if entry is not None and entry.label:
            row |= {"own": True, "label": entry.label, "large": entry.large}
        out[object_id] = row
    return out


def grasp_types(
    config: SynthConfig, results: list[SequenceResult], examples: dict[str, list[dict]], stats: dict[str, dict]
) -> dict[str, dict]:
    """type -> planned and written sequences, their share of all written ones, its grasp candidates and those
    accepted (per hand, all objects), what the written sequences' accepted grasps show
    (``grip.synth.grasp_types.measured_type``, per grasping hand and grasp), their contact and phase statistics
    (``kind_statistics``), the requirement in words and the type's contact-sheet examples."""
    written = sum(r.ok for r in results)
    out = {}
    for name, (mine, done) in _kinds(results, "grasp_type").items():
        candidates = sum(s.get("per_type", {}).get(name, {}).get("candidates", 0) for s in stats.values())
        accepted = sum(s.get("per_type", {}).get(name, {}).get("accepted", 0) for s in stats.values())
        out[name] = {
            "planned": len(mine),
            "written": len(done),
            "share_of_written": len(done) / written if written else None,
            "candidates": candidates,
            "accepted": accepted,
            "acceptance_rate": accepted / candidates if candidates else None,
            "measured_hands": dict(Counter(m for r in done for m in r.measured_types)),
            **kind_statistics(done, config.motion.fps),
            "requires": grasp_type(name).describe(config.grasp.min_fingers),
            "examples": examples.get(name, []),
        }
    return out


def _kinds(results: list[SequenceResult], field: str) -> dict[str, tuple[list, list]]:
    """kind (the results' ``field``; "" left out) -> (its results, the written ones), kinds in order."""
    out = {}
    for name in sorted({getattr(r, field) for r in results} - {""}):
        mine = [r for r in results if getattr(r, field) == name]
        out[name] = (mine, [r for r in mine if r.ok])
    return out


def kind_statistics(done: list[SequenceResult], fps: float) -> dict:
    """Contact and phase statistics of written sequences: mean seconds of each phase, the share of frames with a
    hand in contact, mean depth and penetration volume of the held frames, the 1 s hold share of the carried
    frames checked."""
    frames = sum(r.frames for r in done)
    checked = sum(r.carried_checked for r in done)
    phases = sorted({p for r in done for p in r.phase_frames})
    return {
        "mean_phase_seconds": {
            p: round(float(np.mean([r.phase_frames.get(p, 0) for r in done])) / fps, 3) for p in phases
        }
        if done
        else {},
        "contact_share": sum(r.contact_frames for r in done) / frames if frames else None,
        "mean_depth_mm": float(np.mean([r.depth_mm for r in done])) if done else None,
        "mean_volume_cm3": float(np.mean([r.volume_cm3 for r in done])) if done else None,
        "carried_hold_share": sum(r.carried_held for r in done) / checked if checked else None,
    }


def finger_adjustments(results: list[SequenceResult], examples: dict[str, list[dict]]) -> dict[str, dict]:
    """kind -> jobs that asked for it, written sequences, those written with the adjustment laid (a grasp with
    a spare finger and a long enough carried hold), and the frames where the fingers change most that went
    through the 1 s hold (all of them held: a gate)."""
    out = {}
    for name, (mine, done) in _kinds(results, "finger_adjustment").items():
        out[name] = {
            "planned": len(mine),
            "written": len(done),
            "with_adjustment": sum(bool(r.adjusted) for r in done),
            "frames_checked": sum(r.adjusted_checked for r in done),
            "frames_held": sum(r.adjusted_held for r in done),
            "examples": examples.get(name, []),
        }
    return out


def use_motions(results: list[SequenceResult], examples: dict[str, list[dict]]) -> dict[str, dict]:
    """kind -> jobs that asked for it, written sequences, compositions tried and rejected, and the carried frames
    checked and held of the written ones."""
    out = {}
    for name, (mine, done) in _kinds(results, "use_motion").items():
        out[name] = {
            "planned": len(mine),
            "written": len(done),
            "compositions": sum(r.attempts for r in mine),
            "rejected": sum(len(r.rejected) for r in mine),
            "carried_checked": sum(r.carried_checked for r in done),
            "carried_held": sum(r.carried_held for r in done),
            "examples": examples.get(name, []),
        }
    return out


def written_gates(config: SynthConfig, results: list[SequenceResult]) -> dict:
    """What the gates read on the composed sequences: thresholds, readings of the written ones, rejections."""
    ok = [r for r in results if r.ok]
    reasons: Counter = Counter()
    for r in results:
        for reason in r.rejected:
            kind, _, detail = reason.partition(": ")
            for failure in detail.split("; ") if kind == "gates" else ["out of reach or unnatural"]:
                reasons[_gate_name(failure) if kind == "gates" else f"composition {failure}"] += 1
    return {
        "thresholds": {
            "max_depth_mm": config.grasp.max_depth * 1000,
            "max_volume_cm3": config.grasp.max_volume_cm3,
            "min_fingers_besides_thumb": config.grasp.min_fingers,
            "min_rule_share": config.min_rule_share,
            "min_hold_share": config.min_hold_share,
            "carried_checks": config.carried_checks,
            "volume_frames": config.volume_frames,
        },
        "compositions": sum(r.attempts for r in results),
        "rejected": sum(len(r.rejected) for r in results),
        "rejected_by": dict(sorted(reasons.items())),
        "written_depth_mm": _summary([r.depth_mm for r in ok]),
        "written_volume_cm3": _summary([r.volume_cm3 for r in ok]),
    }


def _gate_name(failure: str) -> str:
    for key, name in (
        ("deep", "depth"),
        ("penetration", "volume"),
        ("fingers in contact", "contact"),
        ("5-step", "rule"),
        ("1 s hold", "hold"),
        ("never lifted", "not lifted"),
    ):
        if key in failure:
            return name
    return failure


def write_card(card: dict, out: Path) -> None:
    """``card.json`` and a readable ``card.md`` (both written atomically)."""
    for name, text in (("card.json", json.dumps(card, indent=1)), ("card.md", card_markdown(card))):
        tmp = out / f".{name}.tmp"
        tmp.write_text(text)
        os.replace(tmp, out / name)


def _written_gates_markdown(w: dict) -> str:
    t = w["thresholds"]
    return (
        f"Every written sequence passed, on its own frames: depth <= {t['max_depth_mm']:g} mm and its grasp "
        f"type's contacts (power: thumb + {t['min_fingers_besides_thumb']} fingers) on every held frame, volume <= "
        f"{t['max_volume_cm3']:g} cm^3 on {t['volume_frames']} held frames (+ the deepest), the 5-step rule on >= "
        f"{t['min_rule_share']:.0%} and the 1 s hold on >= {t['min_hold_share']:.0%} of {t['carried_checks']} "
        f"carried frames. Compositions {w['compositions']}, rejected {w['rejected']}: {w['rejected_by']}. "
        f"Written depth (mm): {w['written_depth_mm']}; volume (cm^3): {w['written_volume_cm3']}."
    )


def _examples_markdown(types: dict) -> list[str]:
    """Each kind's contact sheets (keyframes; wide view, input hands, ground-truth hands) as images."""
    lines = []
    for name, v in types.items():
        for e in v.get("examples", []):
            what = f"{name}: `{e['sequence']}` ({e['object']})"
            lines += ["", f"![{what}]({e['png']})" if "png" in e else f"{what}: no sheet ({e['error']})"]
    return lines


def _share(value: float | None) -> str:
    return "-" if value is None else f"{value:.0%}"


def _type_row(name: str, v: dict) -> str:
    seconds = v.get("mean_phase_seconds", {})
    phases = " / ".join(
        f"{seconds[p]:.2f}" if p in seconds else "-" for p in ("approach", "grasp", "manipulation", "release")
    )
    accepted = f"{v.get('candidates', '-')} -> {v.get('accepted', '-')}"
    return (
        f"| {name} | {v['planned']} | {v['written']} | {_share(v['share_of_written'])} | {accepted} | "
        f"{v['measured_hands']} | {_share(v.get('contact_share'))} | {phases} | {v['requires']} |"
    )


ADJUSTMENT_COLUMNS = {
    "planned": "planned",
    "written": "written",
    "with_adjustment": "with the adjustment",
    "frames_checked": "changed frames through the 1 s hold",
    "frames_held": "held",
}
USE_COLUMNS = {
    "planned": "planned",
    "written": "written",
    "compositions": "compositions",
    "rejected": "rejected",
    "carried_checked": "carried frames checked",
    "carried_held": "held",
}


def _kind_table(title: str, columns: dict[str, str], kinds: dict) -> list[str]:
    """A section with one row per kind (``columns``: key -> header) and the kinds' example sheets."""
    if not kinds:
        return []
    lines = ["", f"## {title}", "| kind | " + " | ".join(columns.values()) + " |", "|---" * (len(columns) + 1) + "|"]
    for name, v in kinds.items():
        lines.append("| " + " | ".join(map(str, (name, *(v[k] for k in columns)))) + " |")
    return lines + _examples_markdown(kinds)


def card_markdown(card: dict) -> str:
    g = card["gates"]
    vol = g["accepted_volume_cm3"]
    lines = [
        f"# Synthetic dataset card: {card['name']}",
        "",
        f"Generated by grip.synth with seed {card['seed']}, config hash `{card['config_hash']}`, in "
        f"{card['generation_seconds']} s ({card['frames_per_second_generated']} frames/s of the sequences this run "
        f"finished; {card.get('resumed_sequences', 0)} found done by an earlier run).",
        "",
        "| split | sequences | frames | objects |",
        "|---|---|---|---|",
    ]
    for name, s in card["per_split"].items():
        lines.append(f"| {name} | {s['sequences']} | {s['frames']} | {len(s['objects'])} |")
    lines += [
        "",
        f"Hands: {card['hands']}. Failed sequences: {len(card['failed_sequences'])}. "
        f"Unusable objects: {len(card['unusable_objects'])}.",
        "",
        "## Grasp types",
        "| type | planned | written | share of written | candidates -> accepted | hands whose contacts show "
        "| contact share | mean s approach / grasp / manipulation / release | requires |",
        "|---|---|---|---|---|---|---|---|---|",
        *(_type_row(k, v) for k, v in card["grasp_types"].items()),
        *_examples_markdown(card["grasp_types"]),
        *_kind_table("Finger adjustments while held", ADJUSTMENT_COLUMNS, card.get("finger_adjustments", {})),
        *_kind_table("Use motions", USE_COLUMNS, card.get("use_motions", {})),
        "",
        "## Grasp gates",
        f"Candidates {g['candidates']}: depth <= 5 mm {g['passed_depth']}, volume <= 1 cm^3 {g['passed_volume']}, "
        f"the type's contacts {g['passed_contact']}, 5-step rule {g['passed_rule']}, 1 s hold {g['passed_hold']}, "
        f"touches (no physics gate) {g.get('touches', 0)} (acceptance {g['acceptance_rate']}).",
        f"Accepted grasps' penetration volume: {vol}.",
        "",
        "## Gates on the written frames",
        _written_gates_markdown(card["written_gates"]),
        "",
        "## Physics of carried frames",
        f"{card['carried_physics']}",
        "",
        "## Objects per split",
    ]
    for name, s in card["per_split"].items():
        lines.append(f"- {name}: {', '.join(s['objects'])}")
    own = {k: v for k, v in card.get("per_object", {}).items() if v.get("own")}
    if own:
        lines += [
            "",
            "## Own objects",
            "Grasp candidates per hand; past the contact gate (depth, volume and the type's contacts), per hand; "
            "past the 5-step rule and accepted (the 1 s hold), per grasp set.",
            "",
            "| object | class | hands | planned | written | candidates | past contact | past rule | accepted |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for key, v in own.items():
            hands = "both" if v["large"] else "one or both"
            row = (key, v["label"], hands, v["planned"], v["written"], v["candidates"])
            row += (v.get("past_contact", "-"), v.get("past_rule", "-"), v["accepted"])
            lines.append("| " + " | ".join(map(str, row)) + " |")
    return "\n".join(lines) + "\n"
