"""Start-up: ``grip --help``, and the time a workflow job takes from its process start to its first input read.

``cli_help_s``: median wall time of ``<venv>/bin/grip --help`` (5 runs, 3 with ``--quick``).
``job_startup_s``: the median over the per-sequence commands the Snakemake rules run (prepare,
clean-mesh, sensors, predict-stage anet/cnet/rnet, check-physics, metrics, render, export) of the
time from just before ``subprocess.Popen`` to the command's first open of one of its rule inputs,
each command started as the real ``grip.cli.main`` with the arguments its rule gives, on real inputs
(a 30-frame canonical Anny sequence written by ``write_sequence``, a box mesh, the packaged
weights) and stopped at that read (``bench/first_read.py``). This counts the interpreter start and
every import and set-up the command does before reading. Per command: the median of 3 runs, which
input it opened first and the heavy libraries loaded by then; ``job_startup_cpu_s``: the same for
the CPU time (user + system) the process used up to then, which a busy machine disturbs less.
``--quick``: one run each of prepare, predict-stage cnet, metrics and export. ``import_torch_s``: a
process doing only ``import torch``.

The inputs' contents matter only up to the first read; ``predict-stage cnet`` gets an empty shard
folder, since it opens its CNet file before the folder (``first_input`` says so).
"""

from __future__ import annotations

import hashlib
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FIRST_READ = Path(__file__).resolve().parent / "first_read.py"
BIN = Path(sys.executable).parent
N_FRAMES = 30
ANNY_JOINTS = 104
CUBE_PLY = """ply
format ascii 1.0
element vertex 8
property float x
property float y
property float z
element face 12
property list uchar int vertex_indices
end_header
-0.03 -0.03 -0.03
0.03 -0.03 -0.03
0.03 0.03 -0.03
-0.03 0.03 -0.03
-0.03 -0.03 0.03
0.03 -0.03 0.03
0.03 0.03 0.03
-0.03 0.03 0.03
3 0 2 1
3 0 3 2
3 4 5 6
3 4 6 7
3 0 1 5
3 0 5 4
3 1 2 6
3 1 6 5
3 2 3 7
3 2 7 6
3 3 0 4
3 3 4 7
"""


COMMANDS = {  # command -> (arguments as its Snakemake rule gives them, the rule's inputs)
    "prepare": ("prepare {sequence} --out {out}/input.h5 --mesh {mesh} --input-hands flat", ("sequence", "mesh")),
    "clean-mesh": (
        "clean-mesh --from-sequence {sequence} --out {out}/box.ply --report {out}/box.json",
        ("sequence", "mesh"),
    ),
    "sensors": ("sensors {sequence} --mesh {mesh} --out {out}/sensors", ("sequence", "mesh")),
    "predict-stage anet": (
        "predict-stage anet {sequence} --mesh {mesh} --anet {anet} --out {out}/anet.h5",
        ("sequence", "mesh", "anet"),
    ),
    "predict-stage cnet": (
        "predict-stage cnet {sequence} --shards {shards} --cnet {cnet} --out {out}/cnet.h5",
        ("sequence", "shards", "cnet"),
    ),
    "predict-stage rnet": (
        "predict-stage rnet {sequence} --mesh {mesh} --rnet {rnet} --out {out}/rnet.h5",
        ("sequence", "mesh", "rnet"),
    ),
    "check-physics": ("check-physics {sequence} --mesh {mesh} --out {out}/physics.json", ("sequence", "mesh")),
    "metrics": (
        "metrics {sequence} --mesh {mesh} --out {out}/metrics.json --npz {out}/metrics.npz",
        ("sequence", "mesh"),
    ),
    "render": (
        "render {sequence} --upgraded {sequence} --mesh {mesh} --mp4 {out}/preview.mp4 --png {out}/preview.png",
        ("sequence", "mesh"),
    ),
    "export": ("export {sequence} --format hdf5 --out {out}/export.h5", ("sequence",)),
}
QUICK_COMMANDS = ["prepare", "predict-stage cnet", "metrics", "export"]
NOT_MEASURED = {
    "predict": "not a workflow job (the rules run predict-stage)",
    "ingest": "reads a raw dataset in an adapter's format, not a canonical file",
}


def _median_wall_s(cmd: list[str], runs: int) -> float:
    """Median wall time of a command run to completion (output discarded)."""
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
        times.append(time.perf_counter() - start)
    return round(statistics.median(times), 3)


def _inputs(folder: Path) -> dict[str, Path]:
    """A canonical Anny sequence naming a box mesh (its raw and cleaned mesh), an empty shard folder, the weights."""
    import numpy as np

    from grip.data.sequence import Sequence, write_sequence
    from grip.paths import PACKAGE_DIR

    mesh = folder / "box.ply"
    mesh.write_text(CUBE_PLY)
    position = np.zeros((N_FRAMES, 3))
    seq = Sequence(
        sequence_id="bench_box_1",
        body_model="anny",
        shape=np.full(6, 0.5),
        root_orient=position,
        root_transl=position + 0.9,
        pose=np.zeros((N_FRAMES, ANNY_JOINTS - 1, 3)),
        fps=30.0,
        object_id="box",
        object_mesh=mesh.name,
        object_mesh_sha256=_digest(mesh),
        object_rotation=np.tile(np.eye(3), (N_FRAMES, 1, 1)),
        object_transl=position + 0.5,
        provenance={"source_file": "bench", "split": "test"},
    )
    for name in ("shards", "out"):
        (folder / name).mkdir()
    files = {"sequence": write_sequence(seq, folder / "bench_box_1.h5"), "mesh": mesh}
    files |= {name: folder / name for name in ("shards", "out")}
    weights = PACKAGE_DIR / "models" / "weights"
    return files | {kind: weights / f"{kind}.safetensors" for kind in ("anet", "cnet", "rnet")}


def _digest(path: Path) -> str:
    """sha256 of a file, first 16 hex characters (as ``grip.body.hands.file_digest``)."""
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def _commands(files: dict[str, Path]) -> dict[str, tuple[list[str], list[Path]]]:
    """command -> (its arguments, the rule's input files), from ``COMMANDS``."""
    names = {key: str(path) for key, path in files.items()}
    return {
        name: (args.format(**names).split(), [files[key] for key in inputs])
        for name, (args, inputs) in COMMANDS.items()
    }


def _first_read(args: list[str], inputs: list[Path], marker: Path, timeout: float = 300.0) -> dict:
    """Seconds from process start to the command's first open of an input, that input, the libraries loaded."""
    marker.unlink(missing_ok=True)
    cmd = [sys.executable, str(FIRST_READ), str(marker), os.pathsep.join(str(p.resolve()) for p in inputs), "--", *args]
    used = _children_cpu_s()
    start = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=marker.parent)
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise RuntimeError(f"grip {' '.join(args[:2])}: no input read within {timeout:g} s") from None
    if not marker.is_file():
        raise RuntimeError(
            f"grip {' '.join(args[:2])} exited ({proc.returncode}) before reading an input: "
            f"{err.decode(errors='replace')[-800:]}"
        )
    when, path, loaded = marker.read_text().split("\n")[:3]
    cpu = _children_cpu_s() - used
    return {"seconds": float(when) - start, "cpu_s": cpu, "first_input": Path(path).name, "loaded": loaded.split()}


def _children_cpu_s() -> float:
    """User + system CPU seconds of the finished children so far (this process runs one at a time)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _job_startups(folder: Path, commands: list[str], runs: int) -> dict[str, dict]:
    """command -> its median start-up of ``runs``, with the first run's first input and loaded libraries."""
    results = {}
    for name, (args, inputs) in _commands(_inputs(folder)).items():
        if name in commands:
            figures = [_first_read(args, inputs, folder / "first_read.txt") for _ in range(runs)]
            results[name] = figures[0] | {
                key: round(statistics.median(f[key] for f in figures), 3) for key in ("seconds", "cpu_s")
            }
    return results


def run(quick: bool = False) -> dict:
    runs, commands = (1, QUICK_COMMANDS) if quick else (3, list(COMMANDS))
    _median_wall_s([sys.executable, "-c", "import torch"], 1)  # warm the page cache
    import_torch = _median_wall_s([sys.executable, "-c", "import torch"], runs)
    cli_help = _median_wall_s([str(BIN / "grip"), "--help"], 3 if quick else 5)
    with tempfile.TemporaryDirectory() as tmp:
        jobs = _job_startups(Path(tmp), commands, runs)
    per_command = {name: r["seconds"] for name, r in jobs.items()}
    cpu = {name: r["cpu_s"] for name, r in jobs.items()}
    return {
        "cli_help_s": cli_help,
        "job_startup_s": round(statistics.median(per_command.values()), 3),
        "job_startup_s_per_command": per_command,
        "job_startup_cpu_s": round(statistics.median(cpu.values()), 3),
        "job_startup_cpu_s_per_command": cpu,
        "first_input_per_command": {name: r["first_input"] for name, r in jobs.items()},
        "loaded_at_first_read": {name: r["loaded"] for name, r in jobs.items()},
        "import_torch_s": import_torch,
        "commands_measured": list(jobs),
        "commands_not_measured": NOT_MEASURED | {name: "not in --quick" for name in COMMANDS if name not in jobs},
        "runs_per_command": runs,
    }
