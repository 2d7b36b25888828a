"""The project's real Snakemake run from a test: one command line for every workflow test."""

from __future__ import annotations

import itertools
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def snakemake_env() -> dict[str, str]:
    """This environment with the test interpreter's folder first on PATH (the rules call ``grip``)."""
    return dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")


def snakemake_command(workdir: Path, *args: str, configfile: Path | None = None) -> list[str]:
    """``python -m snakemake`` on the project's Snakefile in ``workdir`` (config: ``workdir/config.yaml``)."""
    config = configfile if configfile is not None else workdir / "config.yaml"
    return [
        sys.executable,
        "-m",
        "snakemake",
        "--snakefile",
        str(ROOT / "Snakefile"),
        "--directory",
        str(workdir),
        "--configfile",
        str(config),
        "--cores",
        "2",
        *args,
    ]


def snakemake(
    workdir: Path, *args: str, configfile: Path | None = None, timeout: int = 900
) -> subprocess.CompletedProcess:
    """Run Snakemake to the end; stdout and stderr captured."""
    cmd = snakemake_command(workdir, *args, configfile=configfile)
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=snakemake_env())


# The per-sequence stages: one rule per chunk of sequences, named <stage>_<object>_<k> (workflow/rules/common.smk).
CHUNK_STAGES = (
    *("convert", "ingest", "retarget_body", "denoise_arms", "sensors", "predict_hands", "refine_hands"),
    *("retarget_hands", "check_physics", "compute_metrics", "render_preview", "export"),
)


def stage_of(rule: str) -> str:
    """The stage of a chunk rule (``check_physics_duck_0`` -> ``check_physics``); other rules as they are."""
    return next((stage for stage in CHUNK_STAGES if rule.startswith(f"{stage}_")), rule)


def job_stats(text: str, by_stage: bool = True) -> dict[str, int]:
    """rule -> jobs in Snakemake's "Job stats" table of ``text`` (no "total"; {} when there is nothing to do);
    ``by_stage``: the chunk rules of a stage summed under the stage's name (its number of chunk jobs)."""
    if "Nothing to be done" in text:
        return {}
    table = text.split("Job stats:", 1)[1].split("\n\n", 1)[0]
    stats: dict[str, int] = {}
    for m in re.finditer(r"^(\w+)\s+(\d+)$", table, re.M):
        if m.group(1) != "total":
            name = stage_of(m.group(1)) if by_stage else m.group(1)
            stats[name] = stats.get(name, 0) + int(m.group(2))
    return stats


def shell_commands(text: str) -> list[tuple[str, list[str]]]:
    """(rule, words) of every job in the output of ``--dry-run --printshellcmds``: each shell command split the
    way a POSIX shell splits it into words (``shlex.split``; a command runs on until the next blank line). A chunk
    job (``grip batch`` of JSON jobs) gives (its stage, ``["grip", *argv]``) for each of its sequences."""
    commands, rule, lines = [], None, iter(text.splitlines())
    for line in lines:
        if found := re.match(r"^(?:local)?(?:rule|checkpoint) (\w+):$", line):
            rule = found.group(1)
        elif line.startswith("Shell command: "):
            command = [line.removeprefix("Shell command: ")]
            command += list(itertools.takewhile(str.strip, lines))
            commands += batch_commands(rule, shlex.split("\n".join(command)))
    return commands


def batch_commands(rule: str, words: list[str]) -> list[tuple[str, list[str]]]:
    """A ``grip batch`` command's jobs as (stage, grip command words); any other command as it is."""
    if words[:2] != ["grip", "batch"]:
        return [(rule, words)]
    jobs = [json.loads(word) for word in words[2:] if word.startswith("{")]
    return [(stage_of(rule), ["grip", *job["argv"]]) for job in jobs]
