"""The .test/ configurations (the workflow catalog's convention), a matrix: each one's dry run plans its targets.

``.test/config/config.yaml`` (tiny) is also the base of tests/workflow/test_workflow.py's real run.
"""

from __future__ import annotations

import pytest
import yaml

from tests.workflow.run import ROOT, job_stats, shell_commands, snakemake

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
    planned = set(job_stats(text))  # chunk rules by their stage
    assert rules <= planned, f"{name}: {sorted(rules - planned)} not planned"
    smplx_dir = (yaml.safe_load(configfile.read_text()).get("body_model") or {}).get("smplx_dir")
    if smplx_dir:  # the body-model options reach every command that loads a body (chunk jobs: each sequence's)
        commands = [words for _, words in shell_commands(text)]
        for command in (
            "ingest",
            "prepare",
            "sensors",
            "predict-stage",
            "check-physics",
            "metrics",
            "render",
            "export",
            "train",
        ):
            found = [w for w in commands if w[:2] == ["grip", command]]
            assert found and all(w[w.index("--smplx-dir") + 1] == smplx_dir for w in found), command
