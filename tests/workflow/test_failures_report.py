"""After a run with failures: failures.json says what failed (or was cancelled), and ``snakemake --report`` packs
what finished and names the rest.

One good sequence and one corrupt file (test_workflow.py's tiny canonical setup): a ``--keep-going`` run and its
report; a run cancelled with Ctrl-C (SIGINT to Snakemake and its jobs) while a new sequence's first job runs, and
its report; a run whose failures.json cannot be written.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time
import zipfile
from pathlib import Path

import pytest

from tests.workflow.run import snakemake, snakemake_command, snakemake_env
from tests.workflow.test_workflow import write_sequence_file, write_tiny_config

pytestmark = pytest.mark.slow  # three real runs and two reports: 6 to 8 min here (2 cores shared with other work)


@pytest.fixture(scope="module")
def failed_run(tmp_path_factory, anny):
    """A finished ``--keep-going`` run: sequence a done, the corrupt d failed (its mesh cannot be cleaned)."""
    work = tmp_path_factory.mktemp("failures")
    data = work / "data"
    data.mkdir()
    write_sequence_file(data, anny, "a", "box_small", 1.0)
    (data / "d.h5").write_bytes(b"\x89HDF\r\n\x1a\n but truncated")
    write_tiny_config(work, data, anny)
    out = snakemake(work, "--keep-going")
    assert out.returncode != 0
    return work


def report_folder(work: Path) -> Path:
    return work / "results" / "wt" / "report"


def leftovers(folder: Path) -> list[str]:
    """Partial files (atomic writes' temporaries) left in ``folder``."""
    return sorted(p.name for p in folder.iterdir() if ".tmp" in p.name or p.name.startswith("."))


def zip_text(archive: Path) -> dict[str, str]:
    """Name -> text of every entry of a report zip."""
    with zipfile.ZipFile(archive) as z:
        return {name: z.read(name).decode(errors="replace") for name in z.namelist()}


def caption_names(entries: dict[str, str], item: str) -> bool:
    """Whether the Summary caption lists ``item`` among the sequences not in the report (a docutils list item
    of report.html, whose HTML sits JSON-escaped in a script)."""
    pattern = re.compile(r'Not in this report.{0,2000}?<li><tt class=\\?"docutils literal\\?">' + re.escape(item), re.S)
    return any(pattern.search(text) for text in entries.values())


def test_the_report_after_a_keep_going_run_packs_what_finished_and_names_the_failure(failed_run):
    failures = json.loads((report_folder(failed_run) / "failures.json").read_text())
    assert list(failures) == ["d"] and failures["d"]["stage"] == "clean_mesh" and "d.h5" in failures["d"]["error"]
    assert "cancelled" not in failures["d"]
    assert leftovers(report_folder(failed_run)) == []
    out = snakemake(failed_run, "--report", "report.zip", timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    entries = zip_text(failed_run / "report.zip")
    files = {Path(name).name for name in entries}  # report/data/raw/<hash>/<file name>
    assert {"a.mp4", "a.png", "box_small.json", "summary.html"} <= files, files
    assert not [f for f in files if f.startswith(("d.", "unreadable_d"))], files
    assert caption_names(entries, "d (failed at clean_mesh)")


def test_a_cancelled_run_says_cancelled_and_its_report_still_packs(failed_run, anny):
    """Ctrl-C while the jobs of a new sequence c run: c is "cancelled" (its killed job's log has no error of its
    own), d stays a failure or is cancelled too (its clean_mesh may have been killed), never "no log". c joins
    a's chunk, whose jobs rerun a too: a is cancelled at the stage that was rerunning, or untouched."""
    write_sequence_file(failed_run / "data", anny, "c", "box_small", 1.0, n_frames=20)
    ingest_log = failed_run / "logs" / "ingest" / "wt" / "c.log"
    proc = subprocess.Popen(
        snakemake_command(failed_run, "--keep-going"),
        env=snakemake_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None and not ingest_log.is_file():
            time.sleep(0.2)
        assert proc.poll() is None, "the run ended before c's first job started"
        time.sleep(1.0)  # the job is under way
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        assert proc.wait(timeout=300) != 0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    failures = json.loads((report_folder(failed_run) / "failures.json").read_text())
    assert {"c", "d"} <= set(failures) <= {"a", "c", "d"}, failures
    assert "a" not in failures or failures["a"]["cancelled"] is True, failures
    assert failures["c"]["cancelled"] is True and failures["c"]["error"].startswith("cancelled (SIGINT)"), failures
    assert failures["c"]["stage"] in ("ingest", "sensors", "predict_hands"), failures
    assert failures["d"].get("cancelled") or "d.h5" in failures["d"]["error"], failures
    assert "no log" not in json.dumps(failures)
    assert leftovers(report_folder(failed_run)) == []
    out = snakemake(failed_run, "--report", "cancelled.zip", timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    entries = zip_text(failed_run / "cancelled.zip")
    files = {Path(name).name for name in entries}
    assert "a.mp4" in files and not [f for f in files if f.startswith("c.")], files
    assert caption_names(entries, "c (cancelled)") and caption_names(entries, "d (")


def test_onerror_never_raises_when_failures_json_cannot_be_written(failed_run):
    """failures.json taken by a folder: onerror says so and still writes the report; no traceback, no partial file."""
    (failed_run / "data" / "c.h5").unlink()  # only d's failing job is left to run
    taken = report_folder(failed_run) / "failures.json"
    taken.unlink()
    taken.mkdir()
    started = time.time()
    try:
        out = snakemake(failed_run, "--keep-going")
    finally:
        taken.rmdir()
    assert out.returncode != 0
    assert "onerror: results/wt/report/failures.json cannot be written (IsADirectoryError" in out.stderr
    assert "Traceback" not in out.stderr and "At least one job did not complete successfully" in out.stderr
    assert leftovers(report_folder(failed_run)) == []
    assert (report_folder(failed_run) / "summary.html").stat().st_mtime >= started  # the report after the failure
