"""Many ``grip`` commands in one process (``grip batch``): the workflow's chunk jobs.

A chunk job runs one stage for a chunk of sequences. Starting a ``grip`` process costs seconds (torch, trimesh,
pybullet, the body model) where a stage's own work on a sequence is often a fraction of that, so the workflow runs
each stage's commands for a chunk in one process. Each sequence keeps its own command line, log and outputs, and
fails alone: a command that fails (an error, an exception) leaves *failure markers* at its outputs (an empty file,
an empty folder for a folder output) and the chunk goes on. A later stage whose input is a failure marker does not
run that sequence and marks its own outputs failed, so a failure shows at every stage after it; the workflow's
``failures.json`` names the first stage that failed (``grip.workflow.dataset.collect_failures``).

Why markers: Snakemake removes every output of a job that fails, so a chunk job that failed because of one
sequence would lose the others' results. A marker is never mistaken for a result (no reader accepts an empty
file), and a marked output reruns when its inputs change, like any other output.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from grip.files import is_failure_marker, stale_partials


@dataclass(frozen=True)
class BatchJob:
    """One ``grip`` command of a chunk: its words (without ``grip``), log, outputs and the inputs it needs."""

    name: str
    argv: tuple[str, ...]
    log: Path
    outputs: tuple[Path, ...]
    folders: tuple[Path, ...] = ()  # outputs that are folders (a shard folder)
    inputs: tuple[Path, ...] = ()  # one missing or a failure marker: the job does not run

    @classmethod
    def from_json(cls, text: str) -> BatchJob:
        """A job from its JSON object: ``name``, ``argv``, ``log``, ``outputs``, optional ``folders``, ``inputs``."""
        try:
            data = json.loads(text)
            return cls(
                name=str(data["name"]),
                argv=tuple(str(word) for word in data["argv"]),
                log=Path(data["log"]),
                outputs=tuple(Path(p) for p in data.get("outputs", ())),
                folders=tuple(Path(p) for p in data.get("folders", ())),
                inputs=tuple(Path(p) for p in data.get("inputs", ())),
            )
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(
                f"a batch job is not a JSON object with name, argv and log: {text[:200]!r} ({exc})"
            ) from None

    def to_json(self) -> str:
        data = {
            "name": self.name,
            "argv": list(self.argv),
            "log": str(self.log),
            "outputs": [str(p) for p in self.outputs],
        }
        data |= {"folders": [str(p) for p in self.folders], "inputs": [str(p) for p in self.inputs]}
        return json.dumps(data, separators=(",", ":"))


@dataclass
class JobResult:
    name: str
    ok: bool
    seconds: float
    error: str = ""
    skipped: bool = False  # not run: an input is a failure marker


@dataclass
class BatchResult:
    results: list[JobResult] = field(default_factory=list)

    @property
    def failed(self) -> list[str]:
        return [r.name for r in self.results if not r.ok]

    def summary(self) -> dict:
        ran = [r for r in self.results if not r.skipped]
        return {
            "jobs": len(self.results),
            "ok": sum(r.ok for r in self.results),
            "failed": self.failed,
            "not_run_after_an_earlier_failure": [r.name for r in self.results if r.skipped],
            "seconds": round(sum(r.seconds for r in ran), 3),
        }

    def manifest(self) -> dict:
        """The chunk's manifest (a workflow output): each job ok, failed or not run, and its error; no
        wall-clock values, so the same inputs give the same bytes (the seconds go to the chunk's log)."""
        summary = {k: v for k, v in self.summary().items() if k != "seconds"}
        return summary | {"results": [{k: v for k, v in vars(r).items() if k != "seconds"} for r in self.results]}


def mark_failed(job: BatchJob) -> None:
    """Replace whatever ``job`` wrote with failure markers: an empty file per output, an empty folder per folder."""
    for path in job.outputs:
        _remove(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.touch()
    for path in job.folders:
        _remove(path)
        path.mkdir(parents=True, exist_ok=True)


def _remove(path: Path) -> None:
    """Remove an output (file or folder) and the partial files of it that a killed process left."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()
    for partial in stale_partials(path):
        partial.unlink(missing_ok=True)


@contextlib.contextmanager
def output_to(log: Path) -> Iterator[None]:
    """Send the block's stdout and stderr to ``log`` (written anew), both Python's streams and the file
    descriptors 1 and 2 (what pybullet, OpenGL and ffmpeg print goes there too)."""
    log.parent.mkdir(parents=True, exist_ok=True)
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    saved = os.dup(1), os.dup(2)
    with open(log, "w", buffering=1) as file:
        os.dup2(file.fileno(), 1)
        os.dup2(file.fileno(), 2)
        try:
            with contextlib.redirect_stdout(file), contextlib.redirect_stderr(file):
                yield
        finally:
            file.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)


def last_error(log: Path) -> str:
    """A log's last line holding "error", else its last line; "no log" without one."""
    lines = [ln for ln in log.read_text(errors="replace").splitlines() if ln.strip()] if log.is_file() else []
    errors = [ln for ln in lines if "error" in ln.lower()] or lines
    return errors[-1] if errors else "no log"


def run_job(job: BatchJob, main: Callable[[list[str]], int]) -> JobResult:
    """Run one job with ``main`` (``grip.cli.main``), its output in its log; failure markers when it fails."""
    start = time.perf_counter()
    failed_inputs = [p for p in job.inputs if not p.exists() or is_failure_marker(p)]
    if failed_inputs:
        why = "is empty, the failure marker of an earlier stage" if failed_inputs[0].exists() else "does not exist"
        message = f"grip batch: not run: input {failed_inputs[0]} {why} (that stage's log says why)"
        job.log.parent.mkdir(parents=True, exist_ok=True)
        job.log.write_text(message + "\n")
        mark_failed(job)
        return JobResult(job.name, False, time.perf_counter() - start, message, skipped=True)
    for path in (*job.outputs, *job.folders):  # what an earlier run left (Snakemake knows only the manifests)
        _remove(path)
    error = ""
    with output_to(job.log):
        print("grip " + " ".join(job.argv), flush=True)
        try:
            status = main(list(job.argv))
        except SystemExit as exc:  # argparse's errors, a command's SystemExit
            status = exc.code if isinstance(exc.code, int) else 2
            if exc.code and not isinstance(exc.code, int):
                print(f"grip {job.argv[0]}: error: {exc.code}", file=sys.stderr)
        except Exception as exc:  # a bug of one sequence's command: its traceback in its log, the chunk goes on
            traceback.print_exc()
            status, error = 1, f"error: {type(exc).__name__}: {exc}"
        missing = [p for p in (*job.outputs, *job.folders) if status == 0 and not _written(p)]
        if missing:
            print(f"grip batch: error: the command did not write {missing[0]}", file=sys.stderr)
            status = 1
    if status != 0:
        mark_failed(job)
        return JobResult(job.name, False, time.perf_counter() - start, error or last_error(job.log))
    return JobResult(job.name, True, time.perf_counter() - start)


def _written(path: Path) -> bool:
    return path.exists() and not is_failure_marker(path)


def run_batch(jobs: Sequence[BatchJob], main: Callable[[list[str]], int], progress: bool = True) -> BatchResult:
    """Run ``jobs`` one after another in this process; one line per job on stdout (the chunk's log)."""
    result = BatchResult()
    for index, job in enumerate(jobs, 1):
        outcome = run_job(job, main)
        result.results.append(outcome)
        if progress:
            verdict = "ok" if outcome.ok else ("not run" if outcome.skipped else "FAILED")
            detail = f": {outcome.error}" if outcome.error else ""
            print(f"[{index}/{len(jobs)}] {job.name}: {verdict} in {outcome.seconds:.1f} s{detail}", flush=True)
    return result
