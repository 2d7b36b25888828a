"""The report's lead: how good the hands are without ground truth, for the whole dataset and per object, with
the input hands measured the same way beside them, and the worst sequences with links to their previews.

Reads the per-sequence summaries of ``grip metrics`` (``hands``, ``object_unheld_motion``, and ``input_hands``
when the stage was given the input file) and ``grip check-physics`` (carried and ``supported`` readings, and
``input_hands``). Means are pooled like the evaluation tables (``grip.evaluate.tables.aggregate``).
"""

from __future__ import annotations

from typing import Any

from grip.evaluate.tables import aggregate

HAND_SETS = ("generated", "input")
# (header, per-hand key, format)
HAND_COLUMNS = (
    ("penetration R / L (cm^3)", "penetration_exact_cm3_mean", "{:.2f}"),
    ("max depth R / L (mm)", "penetration_depth_mm_max", "{:.1f}"),
    ("labelled frames touching R / L", "labelled_touching_share", "{:.0%}"),
    ("unlabelled frames touching R / L", "unlabelled_touching_share", "{:.0%}"),
    ("slip R / L (mm/frame)", "slip_mm_per_frame", "{:.2f}"),
    ("jitter R / L (m/s^3)", "jitter_mm_s3", "{:.1f}"),
    ("finger flicker p95 R / L (deg/frame)", "finger_step_p95_deg", "{:.1f}"),
)
HEADER = (
    "group",
    "hands",
    "sequences",
    *(h for h, _, _ in HAND_COLUMNS),
    "object moving unheld (frames, cm)",
    "carried: rule / hold (frames)",
    "supported: rule / hold (frames)",
)
DISPLAY_SIDES = ("right", "left")  # the paper's R / L order
SCALE = {"jitter_mm_s3": 1e-3}  # shown in m/s^3


class Link(str):
    """A table cell that links to ``url`` (relative to the report folder)."""

    url: str

    def __new__(cls, text: str, url: str) -> Link:
        cell = super().__new__(cls, text)
        cell.url = url
        return cell


def hand_set_records(metrics: dict[str, dict], physics: dict[str, dict], hand_set: str) -> dict[str, dict[str, Any]]:
    """Per sequence, the ``aggregate`` record of the ``generated`` or the ``input`` hands (absent: left out)."""
    records = {}
    for key in sorted(set(metrics) | set(physics)):
        m, p = metrics.get(key) or {}, physics.get(key)
        if hand_set == "generated":
            records[key] = m | {"physics": p, "unheld": m.get("object_unheld_motion")}
            continue
        inputs = m.get("input_hands")
        if inputs is None and (p or {}).get("input_hands") is None:
            continue
        record = {"frames": m.get("frames", 0), "object_id": m.get("object_id") or (p or {}).get("object_id")}
        if inputs is not None:
            record |= {"hands": inputs["hands"], "unheld": inputs.get("object_unheld_motion")}
        records[key] = record | {"physics": (p or {}).get("input_hands")}
    return records


def pooled(records: list[dict[str, Any]]) -> dict[str, Any]:
    """``aggregate`` of the records, with the unheld object motion summed."""
    out = aggregate([r for r in records if "hands" in r or r.get("physics")])
    unheld = [r["unheld"] for r in records if r.get("unheld")]
    out["unheld"] = {"frames": sum(u["frames"] for u in unheld), "travel_cm": sum(u["travel_cm"] for u in unheld)}
    out["sequences"] = len(records)
    return out


def format_value(value: Any, spec: str = "{:.2f}") -> str:
    """A table cell: ``spec`` applied to ``value``, "-" for None."""
    return "-" if value is None else spec.format(value)


def _row(group: str, hand_set: str, pool: dict[str, Any]) -> list[str]:
    hands = pool.get("hands") or {}
    cells = [group, hand_set, str(pool["sequences"])]
    for _, key, spec in HAND_COLUMNS:
        values = [(hands.get(side) or {}).get(key) for side in DISPLAY_SIDES]
        values = [None if v is None else v * SCALE.get(key, 1.0) for v in values]
        cells.append(" / ".join(format_value(v, spec) for v in values))
    unheld = pool["unheld"]
    cells.append(f"{unheld['frames']}, {unheld['travel_cm']:.1f}" if pool.get("hands") else "-")
    physics = pool.get("physics") or {}
    supported = physics.get("supported") or {}
    for readings in (physics, supported):
        shares = [readings.get(k) for k in ("rule_stable_share", "hold_stable_share")]
        checked = f" ({readings['frames_checked']})" if "frames_checked" in readings else ""
        cells.append(" / ".join(format_value(v, "{:.0%}") for v in shares) + checked)
    return cells


def quality_table(metrics: dict[str, dict], physics: dict[str, dict]) -> tuple[list[str], list[list[str]]]:
    """(header, rows): the dataset, then each object; per group the generated hands, then the input hands."""
    rows = []
    sets = {name: hand_set_records(metrics, physics, name) for name in HAND_SETS}
    objects = sorted({str(r.get("object_id", "?")) for r in sets["generated"].values()})
    for group in ("all", *objects):
        for name, records in sets.items():
            chosen = [r for r in records.values() if group == "all" or str(r.get("object_id", "?")) == group]
            if chosen:
                rows.append(_row(group, name, pooled(chosen)))
    return list(HEADER), rows


def worst_sequences(
    metrics: dict[str, dict], physics: dict[str, dict], previews: dict[str, str], count: int = 5
) -> tuple[list[str], list[list[str]]]:
    """(header, rows): the ``count`` sequences with the most penetration and the ``count`` with the lowest
    carried hold share (generated hands), each linked to its preview where one exists."""
    records = hand_set_records(metrics, physics, "generated")

    def penetration(record: dict) -> float:
        hands = record.get("hands") or {}
        values = [(hands.get(s) or {}).get("penetration_exact_cm3_mean") for s in DISPLAY_SIDES]
        return max((v for v in values if v is not None), default=-1.0)

    def hold(record: dict) -> float | None:
        return (record.get("physics") or {}).get("hold_stable_share")

    by_penetration = sorted(records, key=lambda k: (-penetration(records[k]), k))[:count]
    by_hold = sorted((k for k in records if hold(records[k]) is not None), key=lambda k: (hold(records[k]), k))
    rows = []
    for reason, keys in (("most penetration", by_penetration), ("lowest carried hold", by_hold[:count])):
        for key in keys:
            record = records[key]
            name = Link(key, previews[key]) if key in previews else key
            shown = penetration(record)
            rows.append(
                [
                    reason,
                    name,
                    str(record.get("object_id", "?")),
                    "-" if shown < 0 else f"{shown:.2f}",
                    format_value(hold(record), "{:.0%}"),
                ]
            )
    return ["why", "sequence", "object", "penetration, worse hand (cm^3)", "carried: held 1 s"], rows
