"""The .test/ configurations (the workflow catalog's convention), a matrix: each one's dry run plans its targets.

``.test/config/config.yaml`` (tiny) is also the base of tests/workflow/test_workflow.py's real run.
"""

from __future__ import annotations

import pytest
import yaml

from tests.workflow.run import ROOT, snakemake

# config folder -> (targets, rules the dry run must plan)
MATRIX = {
    "config": (("all", "transfer"), {"convert", "clean_mesh", "ingest", "sensors", "report", "transfer_grasp"}),
    "config_synth": (("all",), {"synth"}),  # before synth ran: the checkpoint only
    "config_train": (
        ("all", "train", "evaluate", "transfer"),
        {"denoise_arms", "train_cnet", "train_variant", "train_rnet", "train_anet", "evaluate", "transfer_grasp"},
    ),
}


def test_every_test_config_is_in_the_matrix():
    assert {p.parent.name for p in (ROOT / ".test").glob("*/config.yaml")} == set(MATRIX)


@pytest.mark.parametrize("name", sorted(MATRIX))
def test_a_test_config_plans_its_targets(name, tmp_path):
    targets, rules = MATRIX[name]
    configfile = ROOT / ".test" / name / "config.yaml"
    out = snakemake(tmp_path, *targets, "--dry-run", "--printshellcmds", configfile=configfile, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    text = out.stdout + out.stderr
    planned = {line.split()[0] for line in text.split("Job stats:", 1)[1].split("\n\n", 1)[0].splitlines()[3:]}
    assert rules <= planned, f"{name}: {sorted(rules - planned)} not planned"
    smplx_dir = (yaml.safe_load(configfile.read_text()).get("body_model") or {}).get("smplx_dir")
    if smplx_dir:  # the body-model options reach every command that loads a body
        for command in ("grip ingest", "grip prepare", "grip sensors", "grip render", "grip export", "grip train"):
            lines = [ln for ln in text.splitlines() if ln.removeprefix("Shell command: ").startswith(command)]
            assert lines and all(f"--smplx-dir {smplx_dir}" in ln for ln in lines), command
