"""The ``grip`` command line: one subcommand per pipeline stage, each registered by its package's ``cli`` module."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable

Registrar = Callable[[argparse._SubParsersAction], None]


def registrars() -> list[Registrar]:
    """Every package's ``register(sub)``, in the order of ``grip --help``: each adds that package's subcommands.

    A package's ``cli`` module imports only argparse and the standard library at module level (its commands
    import what they run), so building the parser loads no torch.
    """
    from grip.body.cli import register as body  # body-info, body-assets
    from grip.data.cli import register as data  # ingest, validate
    from grip.evaluate.cli import register as evaluate  # metrics, report, evaluate
    from grip.export.cli import register as export  # export
    from grip.inference.cli import register as inference  # predict, predict-stage
    from grip.physics.cli import register as physics  # check-physics
    from grip.render.cli import register as render  # render
    from grip.retarget.cli import register as retarget  # retarget-body, retarget-hands
    from grip.sensors.cli import register as sensors  # sensors
    from grip.synth.cli import register as synth  # synth
    from grip.train.cli import register as train  # train
    from grip.transfer.cli import register as transfer  # transfer
    from grip.workflow.cli import register as workflow  # demo, clean-mesh, table, prepare

    return [
        *(body, data, sensors, render, export, synth, workflow, inference, retarget, train, physics, evaluate),
        transfer,
    ]


class _VersionAction(argparse._VersionAction):
    """``--version`` that looks the version up only when asked (importlib.metadata is slow to import)."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        from grip import __version__

        self.version = f"grip {__version__}"
        super().__call__(parser, namespace, values, option_string)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="grip", description=__doc__)
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", required=True, metavar="<stage>")
    for register in registrars():
        register(sub)
    register_batch(sub)
    return parser


def register_batch(sub: argparse._SubParsersAction) -> None:
    """``grip batch``: here, not in ``grip.workflow.cli``, because it runs this module's ``main`` per job."""
    p = sub.add_parser(
        "batch",
        help="run many grip commands in one process (the workflow's chunk jobs), each with its own log and outputs",
        description="Run grip commands one after another in this process, so the imports, the body model and the "
        "per-object structures load once. Each job is a JSON object: name, argv (the command's words without "
        "'grip'), log, outputs, and optional folders (outputs that are folders) and inputs. A job that fails "
        "leaves failure markers (empty files, empty folders) at its outputs and the others go on; a job whose "
        "input is a failure marker does not run. Exit status 0 once every job ran; the last line is a JSON summary.",
    )
    p.add_argument("jobs", nargs="*", help="jobs, one JSON object per word")
    p.add_argument("--jobs-file", type=argparse.FileType("r"), default=None, help="jobs, one JSON object per line")
    p.add_argument(
        "--summary",
        default=None,
        help="also write the chunk's manifest here (JSON: each job ok or failed, no timings), once every job ran",
    )
    p.set_defaults(func=cmd_batch)


def cmd_batch(args: argparse.Namespace) -> int:
    import json

    from grip.workflow.batch import BatchJob, run_batch

    words = list(args.jobs)
    if args.jobs_file is not None:
        words += [line for line in args.jobs_file.read().splitlines() if line.strip()]
    try:
        jobs = [BatchJob.from_json(word) for word in words]
    except ValueError as exc:
        print(f"grip batch: error: {exc}", file=sys.stderr)
        return 2
    result = run_batch(jobs, main)
    summary = result.summary()
    if args.summary:
        from grip.files import write_json

        write_json(args.summary, result.manifest())
    print(json.dumps(summary))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run one command. A fault of the machine (a full disk, a read-only or missing folder: ``OSError``) is one
    line on stderr and exit status 2, from every command; the commands name their own data errors."""
    args = build_parser().parse_args(argv)
    try:
        status = int(args.func(args) or 0)
    except OSError as exc:
        print(f"grip {args.command}: error: {exc}", file=sys.stderr)
        return 2
    if argv is None and args.command == "batch":
        _exit_now(status)
    return status


def _exit_now(status: int) -> None:
    """End a ``grip batch`` process as soon as its manifest is written, skipping interpreter teardown.

    Tearing down torch and pybullet takes about 0.8 s, while the job's outputs already exist: a Ctrl-C
    landing then leaves Snakemake's incomplete mark on a written manifest (and ``--report`` refuses it).
    Only for the console script (``argv is None``): ``main([...])`` called in a process returns.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


if __name__ == "__main__":
    sys.exit(main())
