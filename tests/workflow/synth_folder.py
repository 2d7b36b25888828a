"""A finished ``grip synth`` output folder without running the generator (minutes): for tests that need the
synth checkpoint's output to exist, some planned sequences written and others failed."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import trimesh

from grip.data.sequence import write_sequence
from grip.demo import BOX_HALF, make_demo_sequence
from grip.files import sha256_file
from grip.synth.config import load_config, plan


def write_synth_folder(folder: Path, synth_config: Path, body, failed: dict[str, str] = {}, n_frames: int = 20):  # noqa: B006
    """``folder`` as ``grip synth synth_config --out folder`` leaves it when the jobs of ``failed`` (sequence id ->
    error) find no grasp: every other planned job a real canonical file ``sequences/<split>/<id>.h5`` (the demo's
    reach, its object a box ``meshes/<object>.ply`` named relative to the file), and ``card.json`` with
    ``sequences_list`` (``ok`` per job) and ``failed_sequences``. Marked finished for Snakemake: a
    ``.snakemake_timestamp`` newer than the synth config. Returns the plan's jobs."""
    jobs = plan(load_config(Path(synth_config)))
    assert set(failed) <= {j.sequence_id for j in jobs}, failed
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    results = []
    for job in jobs:
        ok = job.sequence_id not in failed
        results.append(
            {
                "sequence_id": job.sequence_id,
                "object_id": job.object_id,
                "split": job.split,
                "subject": job.subject,
                "sides": list(job.sides),
                "ok": ok,
                "error": "" if ok else failed[job.sequence_id],
                "frames": n_frames if ok else 0,
            }
        )
        if not ok:
            continue
        mesh = folder / "meshes" / f"{job.object_id}.ply"
        trimesh.creation.box(extents=2 * BOX_HALF).export(mesh)
        seq, _, _ = make_demo_sequence(body, n_frames=n_frames)
        seq.sequence_id, seq.object_id = job.sequence_id, job.object_id
        seq.object_mesh, seq.object_mesh_sha256 = f"../../meshes/{mesh.name}", sha256_file(mesh, chars=16)
        out = folder / "sequences" / job.split / f"{job.sequence_id}.h5"
        out.parent.mkdir(parents=True, exist_ok=True)
        write_sequence(seq, out)
    card = {
        "name": "test",
        "generator": "grip.synth",
        "sequences": sum(r["ok"] for r in results),
        "failed_sequences": {r["sequence_id"]: r["error"] for r in results if not r["ok"]},
        "sequences_list": results,
    }
    (folder / "card.json").write_text(json.dumps(card, indent=1))
    stamp = folder / ".snakemake_timestamp"  # where Snakemake reads a directory output's time
    stamp.touch()
    newer = max(time.time(), Path(synth_config).stat().st_mtime + 1)
    os.utime(stamp, (newer, newer))
    return jobs
