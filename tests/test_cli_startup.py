"""``grip --help`` and every subcommand's ``--help`` import no heavy library (checked in a fresh interpreter)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = (
    *("torch", "warp", "pybullet", "moderngl", "anny", "smplx", "trimesh", "pymeshlab", "manifold3d", "scipy"),
    *("matplotlib", "h5py", "snakemake", "numpy", "safetensors", "yaml", "tqdm"),
)

# In grip.cli.registrars()'s order: grip.body, data, sensors, render, export, synth, workflow, inference, retarget,
# train, physics, evaluate, transfer.
SUBCOMMANDS = (
    *("body-info", "body-assets", "ingest", "validate", "sensors", "render", "export", "synth", "demo"),
    *("clean-mesh", "table", "prepare", "predict", "predict-stage", "retarget-body", "retarget-hands", "train"),
    *("check-physics", "metrics", "report"),
    *("evaluate", "transfer", "batch"),
)
NETWORKS = ("cnet", "rnet", "anet")

# Run in a fresh interpreter: build the parser, print each help (top level, every subcommand, every
# `grip train` network), and report the heavy top-level modules loaded after each one.
PROBE = """
import argparse, contextlib, io, json, sys
import grip.cli

def heavy():
    return sorted({m.split(".")[0] for m in sys.modules} & set(HEAVY))

def subcommands(parser):
    return next(a.choices for a in parser._actions if isinstance(a, argparse._SubParsersAction))

parser = grip.cli.build_parser()
helps = [[]] + [[name] for name in subcommands(parser)]
helps += [["train", net] for net in subcommands(subcommands(parser)["train"])]
report = {"build_parser": heavy(), "subcommands": list(subcommands(parser)), "helps": {}}
for argv in helps:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        grip.cli.build_parser().parse_args([*argv, "--help"])
    report["helps"][" ".join(["grip", *argv])] = {"heavy": heavy(), "usage": "usage: grip" in out.getvalue()}
print(json.dumps(report))
"""


@pytest.fixture(scope="module")
def probe() -> dict:
    code = f"HEAVY = {HEAVY!r}\n{PROBE}"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_building_the_parser_imports_nothing_heavy(probe):
    assert probe["build_parser"] == []


def test_no_help_imports_anything_heavy(probe):
    helps = probe["helps"]
    expected = {"grip"} | {f"grip {name}" for name in SUBCOMMANDS} | {f"grip train {net}" for net in NETWORKS}
    assert set(helps) == expected
    for command, result in helps.items():
        assert result["usage"], f"{command} --help printed no usage"
        assert result["heavy"] == [], f"{command} --help imported {result['heavy']}"


def test_every_subcommand_is_registered_and_listed_in_the_help(probe):
    assert tuple(probe["subcommands"]) == SUBCOMMANDS
    out = subprocess.run([sys.executable, "-m", "grip.cli", "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0
    listed = {line.split()[0] for line in out.stdout.splitlines() if line.startswith("    ") and line.split()}
    assert set(SUBCOMMANDS) <= listed


def test_version_is_looked_up_only_when_asked():
    out = subprocess.run([sys.executable, "-m", "grip.cli", "--version"], capture_output=True, text=True, timeout=60)
    import grip

    assert out.returncode == 0 and out.stdout.strip() == f"grip {grip.__version__}"


def test_predict_stage_reports_missing_options_before_loading_a_model(capsys):
    from grip.cli import main

    assert main(["predict-stage", "cnet", "seq.h5", "--out", "out.h5"]) == 2
    assert "grip predict-stage cnet: error: needs --shards and --cnet" in capsys.readouterr().err
