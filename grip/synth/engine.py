"""``grip synth``: a GRAB-like dataset with ground-truth hands, from Anny and pybullet_data objects.

``plan`` turns a ``SynthConfig`` into jobs (sequence id, object, split, subject, hands);
``generate`` runs them grouped by object (one worker owns an object: its cleaned mesh,
distance structure, physics checker and grasp library) on ``workers`` processes and
writes ``sequences/<split>/<id>.h5``, ``meshes/<object>.ply``,
``grasp_library/<object>.json`` and the dataset card (``card.json``, ``card.md``, with contact sheets of
each grasp type in ``examples/``).

Every random draw of job ``i`` comes from ``default_rng([seed, i])`` and each object's
jobs run in index order, so a seed gives byte-identical sequence files whatever the
number of workers.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import time
from collections import defaultdict
from dataclasses import asdict
from pathlib import Path

from tqdm import tqdm

from grip.synth.card import dataset_card, write_card
from grip.synth.config import Job, SynthConfig, plan, validate
from grip.synth.examples import write_examples
from grip.synth.worker import SequenceResult, run_object

__all__ = ["generate"]


def _progress_path(out: Path, object_id: str) -> Path:
    return out / "progress" / f"{object_id}.json"


def _save_progress(
    out: Path, config: SynthConfig, object_id: str, results: list[SequenceResult], gate: dict, error: str
) -> None:
    """One finished object group, so a later run with the same config resumes after it."""
    path = _progress_path(out, object_id)
    path.parent.mkdir(parents=True, exist_ok=True)
    record = {"config_hash": config.digest(), "results": [asdict(r) for r in results], "gate": gate, "error": error}
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(record))
    os.replace(tmp, path)


def _load_progress(out: Path, config: SynthConfig, object_id: str) -> tuple[list[SequenceResult], dict, str] | None:
    path = _progress_path(out, object_id)
    if not path.is_file():
        return None
    record = json.loads(path.read_text())
    if record.get("config_hash") != config.digest():
        return None
    results = [SequenceResult(**(r | {"sides": tuple(r["sides"])})) for r in record["results"]]
    return results, record["gate"], record["error"]


def generate(config: SynthConfig, out_dir: str | Path, progress: bool = True, resume: bool = True) -> dict:
    """Run every job of ``config`` into ``out_dir``; returns the dataset card (also written).

    Each object's jobs are one group; a finished group is recorded in ``progress/<object>.json``.
    With ``resume``, groups recorded for the same config hash are not run again: a run that was
    stopped (or crashed) continues where it was, with the same files a fresh run writes (groups
    do not share state).
    """
    validate(config)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    jobs = plan(config)
    groups: dict[str, list[Job]] = defaultdict(list)
    for job in jobs:
        groups[job.object_id].append(job)
    results: list[SequenceResult] = []
    stats: dict[str, dict] = {}
    object_errors: dict[str, str] = {}
    tasks = []
    for object_id, group in sorted(groups.items(), key=lambda kv: -len(kv[1])):
        done = _load_progress(out, config, object_id) if resume else None
        if done is None:
            tasks.append((object_id, group, config, out))
            continue
        results += done[0]
        stats[object_id] = done[1]
        if done[2]:
            object_errors[object_id] = done[2]
    resumed = [r.sequence_id for r in results]
    bar = tqdm(total=len(jobs), initial=len(results), desc="synth", unit="seq", disable=not progress)
    for object_id, done, gate, error in _map(run_object, tasks, config.workers):
        _save_progress(out, config, object_id, done, gate, error)
        results += done
        stats[object_id] = gate
        if error:
            object_errors[object_id] = error
        bar.update(len(done))
    bar.close()
    results.sort(key=lambda r: r.sequence_id)
    seconds = time.perf_counter() - start  # of the sequences: the examples below are the card's
    examples = write_examples(out, results, config.card_examples, progress) if config.card_examples else {}
    card = dataset_card(config, results, stats, object_errors, seconds, examples, resumed)
    write_card(card, out)
    return card


def _map(fn, tasks: list, workers: int):
    if workers <= 1 or len(tasks) <= 1:
        yield from map(fn, tasks)
        return
    # One object group per process: a long run's workers grew to 8-14 GB each over 2.5 h (state kept
    # across groups), which starved the machine; groups share nothing, so the output is unchanged.
    with mp.get_context("spawn").Pool(min(workers, len(tasks)), maxtasksperchild=1) as pool:
        yield from pool.imap_unordered(fn, tasks)
