"""Real Snakemake: the `train` and `evaluate` targets on a tiny canonical dataset with ground-truth hands.

Three sequences with a split file (train / val / test), tiny networks trained for one epoch (what
is tested is the DAG and the files, not accuracy): `train` trains ANet, CNet, RNet and an ablation
variant from the dataset's own sensor shards; `evaluate` with `weights: trained` writes the tables
with the model, variant and baseline rows; an edited variant config retrains that variant only.
"""

from __future__ import annotations

import json

import pytest
import yaml

from grip.models import load_model
from grip.sensors import SensorConfig
from tests.workflow.run import ROOT, snakemake
from tests.workflow.test_workflow import planned, write_sequence_file

pytestmark = pytest.mark.slow  # about 3 min: the train and evaluate targets run for real

TINY_CNET = {"model": {"encoder_widths": [32], "latent": 16, "decoder_width": 32, "decoder_blocks": 1}}
TINY = {
    "cnet": TINY_CNET,
    "rnet": {"model": {"width": 32, "blocks": 1}},
    "anet": {"model": {"width": 32, "encoder_blocks": 1, "decoder_blocks": 1, "latent": 8}},
    "no_ltc": {"model": {**TINY_CNET["model"], "consistency": "none"}},
}


@pytest.fixture(scope="module")
def trained_project(tmp_path_factory, anny):
    work = tmp_path_factory.mktemp("train_evaluate")
    data = work / "data"
    data.mkdir()
    for name, object_id, scale in (("a", "box_small", 1.0), ("b", "box_large", 1.2), ("c", "box_mid", 1.1)):
        write_sequence_file(data, anny, name, object_id, scale)
    for name, content in TINY.items():
        (work / f"{name}.yaml").write_text(yaml.safe_dump(content))
    (work / "split.json").write_text(json.dumps({"train": ["a"], "val": ["b"], "test": ["c"]}))
    config = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    config.update(
        dataset="te",
        source={"adapter": "canonical", "root": str(data)},
        physics={"every": 8, "max_frames": 2},
        train={
            **{k: str(work / f"{k}.yaml") for k in ("cnet", "rnet", "anet")},
            "epochs": 1,
            "split_file": str(work / "split.json"),
            "variants": {"no_ltc": str(work / "no_ltc.yaml")},
        },
        evaluate={"weights": "trained", "split": "test", "perturbation": False},
        transfer={"pairs": [{"sequence": "c", "object": "box_small"}]},
    )
    (work / "config.yaml").write_text(yaml.safe_dump(config))
    out = snakemake(work, "train", "evaluate", "transfer")
    assert out.returncode == 0, out.stderr[-4000:]
    return work


def test_train_writes_every_network_and_evaluate_the_tables(trained_project, anny):
    train = trained_project / "results" / "te" / "train"
    for name in ("anet", "cnet", "rnet", "variants/no_ltc"):
        model = load_model(train / name / "model.safetensors", anny, SensorConfig(hand_input="mean", n_future=10))
        assert (train / name / "log.csv").read_text().count("\n") == 2, name  # header + one epoch
        assert (train / name / "curves.png").stat().st_size > 0
        if name == "variants/no_ltc":
            assert model.config.consistency == "none" and model.config.encoder_widths == (32,)
    tables = json.loads((trained_project / "results" / "te" / "evaluate" / "tables.json").read_text())
    assert tables["sequences"] == ["c"]  # the test split only
    rows = tables["rows"]
    expected = {"ground truth", "input flat", "nearest neighbour", "optimisation (TOCH-like)", "CNet", "CNet+RNet"}
    assert expected | {"no_ltc"} <= set(rows)
    assert rows["ground truth"]["hands"]["right"]["mpvpe_mm"] == 0.0
    assert rows["CNet"]["hands"]["right"]["mpvpe_mm"] > 0.0
    assert (trained_project / "benchmarks" / "train_cnet" / "te.tsv").is_file()
    transfer = json.loads((trained_project / "results" / "te" / "transfer" / "c" / "box_small.json").read_text())
    assert transfer["from_object"] == "box_mid" and transfer["to_object"] == "box_small"
    assert transfer["scale"] == pytest.approx(1.1, rel=1e-6)  # box_small grown to box_mid's size


def test_a_changed_variant_config_retrains_that_variant_and_reevaluates_only(trained_project):
    assert planned(trained_project, "train", "evaluate") == {}
    variant = trained_project / "no_ltc.yaml"
    variant.write_text(yaml.safe_dump({"model": {**TINY_CNET["model"], "consistency": "output"}}))
    jobs = planned(trained_project, "train", "evaluate")
    assert jobs == {"train_variant": 1, "train": 1, "evaluate": 1}, jobs


@pytest.mark.parametrize(
    ("section", "value", "message"),
    [
        ("split_file", {"train": ["a", "zzz"], "val": ["b"]}, "'zzz' is not in the dataset"),
        ("transfer", [{"sequence": "a", "object": "teapot"}], "object 'teapot' is not an object of dataset"),
    ],
)
def test_unknown_ids_in_the_config_are_refused(trained_project, tmp_path, section, value, message):
    config = yaml.safe_load((trained_project / "config.yaml").read_text())
    if section == "split_file":
        (tmp_path / "split.json").write_text(json.dumps(value))
        config["train"]["split_file"] = str(tmp_path / "split.json")
    else:
        config["transfer"]["pairs"] = value
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(config))
    out = snakemake(tmp_path, "--dry-run", "train", "transfer")
    assert out.returncode != 0
    assert message in out.stdout + out.stderr
