"""Config values reach the jobs' shell lines as words, never as shell code (README "Security").

Every config string that ends up in a command (the dataset folder, adapter options, the SMPL-X folder, weights,
training configs, the split file) is given here as a name holding command substitutions, backticks, quotes,
spaces and shell operators. A dry run prints every job's command: split as a shell splits it, each value must
come back as one word, exactly. One real job (convert) then runs on a dataset folder with such a name.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from tests.workflow.run import ROOT, shell_commands, snakemake

# A shell would run both substitutions (creating the marker files) and split the name at its spaces.
NASTY = "$(touch marker_dollar) `touch marker_tick` 'single' \"double\" a;b|c&d *"
OPTIONS = {"betas_dir": f"nowhere {NASTY}", "grab_root": "yes", "flat_hand_mean": False}  # "yes" stays a string
GRAB_FILES = ("cup_drink_1", "hand_inspect_1", "mug_drink_1")  # GRAB's train, val and test objects


def flag_values(words: list[str], flag: str) -> list[str]:
    """The word after each ``flag`` in ``words``."""
    return [words[i + 1] for i, word in enumerate(words[:-1]) if word == flag]


@pytest.fixture(scope="module")
def nasty(tmp_path_factory):
    """A GRAB-layout dataset and every path the config names under folders called ``<what> NASTY``; the config
    and the dry run's jobs (all, train, evaluate, transfer): (paths, [(rule, words)])."""
    work = tmp_path_factory.mktemp("security")
    paths = {name: work / f"{name} {NASTY}" for name in ("grab", "smplx", "weights", "train", "meshes")}
    for folder in paths.values():
        folder.mkdir()
    for name in GRAB_FILES:  # listed from the names alone: nothing is read in a dry run
        (paths["grab"] / "s1").mkdir(exist_ok=True)
        (paths["grab"] / "s1" / f"{name}.npz").write_bytes(b"")
    weights = {net: paths["weights"] / f"{net}.safetensors" for net in ("cnet", "rnet", "anet")}
    for file in weights.values():
        file.write_bytes(b"")
    train = {net: shutil.copy(ROOT / "config" / "train" / f"{net}.yaml", paths["train"]) for net in weights}
    variant = shutil.copy(ROOT / "config" / "train" / "ablation" / "no_ltc.yaml", paths["train"])
    split_file = paths["train"] / "split.yaml"
    splits = {"train": ["s1/cup_drink_1"], "val": ["s1/hand_inspect_1"], "test": ["s1/mug_drink_1"]}
    split_file.write_text(yaml.safe_dump(splits))
    config = {
        "dataset": "sec",
        "source": {
            "adapter": "grab",
            "root": str(paths["grab"]),
            "options": OPTIONS,
            "units": "mm",
            "mesh_root": [str(paths["meshes"])],
        },
        "body_model": {"name": "smplx", "smplx_dir": str(paths["smplx"])},
        "arms": {"denoise": True},
        "meshes": {"objects": {"mug": {"allow_open": True}}},
        "weights": {net: str(file) for net, file in weights.items()},
        "train": {**{net: str(file) for net, file in train.items()}, "split_file": str(split_file)},
        "transfer": {"pairs": [{"sequence": "s1/cup_drink_1", "object": "mug"}]},
    }
    config["train"]["variants"] = {"v1": str(variant)}
    (work / "config.yaml").write_text(yaml.safe_dump(config))
    out = snakemake(work, "--dry-run", "--printshellcmds", "all", "train", "evaluate", "transfer", timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    values = {**paths, **{f"weights.{k}": str(v) for k, v in weights.items()}, "split_file": str(split_file)}
    values |= {f"train.{k}": str(v) for k, v in train.items()} | {"variant": str(variant)}
    return {k: str(v) for k, v in values.items()}, shell_commands(out.stdout + out.stderr)


def test_every_config_value_reaches_its_command_as_one_exact_word(nasty):
    values, commands = nasty
    rules = {rule for rule, _ in commands}
    assert rules >= {"convert", "clean_mesh", "ingest", "denoise_arms", "sensors", "predict_hands", "refine_hands"}
    assert rules >= {"check_physics", "compute_metrics", "render_preview", "export", "report", "train_cnet"}
    assert rules >= {"train_variant", "train_rnet", "train_anet", "evaluate", "transfer_grasp"}
    expected = {  # rule -> flag -> the one value each of its commands must pass
        "convert": {"--root": values["grab"], "--mesh-root": values["meshes"], "--units": "mm"},
        "clean_mesh": {"--units": "mm"},
        "denoise_arms": {"--anet": values["weights.anet"]},
        "predict_hands": {"--cnet": values["weights.cnet"]},
        "refine_hands": {"--rnet": values["weights.rnet"]},
        "transfer_grasp": {"--cnet": values["weights.cnet"], "--rnet": values["weights.rnet"]},
        "train_cnet": {"--config": values["train.cnet"], "--train-split": values["split_file"]},
        "train_variant": {"--config": values["variant"], "--train-split": values["split_file"]},
        "train_rnet": {"--config": values["train.rnet"], "--train-split": values["split_file"]},
        "train_anet": {"--config": values["train.anet"], "--train-split": values["split_file"]},
        "evaluate": {f"--{net}": values[f"weights.{net}"] for net in ("cnet", "rnet", "anet")}
        | {"--split-file": values["split_file"]},
    }
    body_commands = 0
    for rule, words in commands:
        for flag, value in expected.get(rule, {}).items():
            assert flag_values(words, flag) == [value], (rule, flag, words)
        smplx = flag_values(words, "--smplx-dir")
        body_commands += bool(smplx)
        assert smplx in ([], [values["smplx"]]), (rule, words)
        options = [v.split("=", 1) for v in flag_values(words, "--option")]
        # grip ingest reads an option's value as YAML: it must read back to the config's own value
        assert {key: yaml.safe_load(value) for key, value in options} == (OPTIONS if rule == "convert" else {})
        for word in words:  # nothing of a value was split off, or run: each word holding one is that value
            if "marker" in word and not word.startswith("betas_dir="):
                assert word in values.values(), (rule, word, words)
    assert body_commands >= 10  # every command that loads a body, ingest and training included


def test_meshes_allow_open_reaches_clean_mesh_only_where_set(nasty):
    """meshes.allow_open (here per object: mug) passes --allow-open to that object's clean_mesh job only."""
    _, commands = nasty
    flags = {
        flag_values(w, "--report")[0].rsplit("/", 1)[1]: "--allow-open" in w for r, w in commands if r == "clean_mesh"
    }
    assert flags == {"cup.json": False, "hand.json": False, "mug.json": True}


@pytest.mark.slow  # a real convert job (28 s); the dry run above checks every value of every rule
def test_a_dataset_folder_named_like_shell_code_is_read_as_named_and_nothing_runs(tmp_path):
    """The real convert job on a one-sequence generic dataset in such a folder (and an SMPL-X folder named so)."""
    from grip.data.sequence import read_sequence

    root = tmp_path / f"demo {NASTY}"
    (root / "meshes").mkdir(parents=True)
    source = shutil.copy(ROOT / "data" / "demo" / "box_large_s00_00000.npz", root)
    shutil.copy(ROOT / "data" / "demo" / "meshes" / "box_large.ply", root / "meshes")
    config = {
        "dataset": "sec",
        "source": {"adapter": "generic", "root": str(root)},
        "body_model": {"smplx_dir": str(tmp_path / f"smplx {NASTY}")},  # passed to grip ingest, unused by generic
    }
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(config))
    target = "results/sec/raw/box_large_s00_00000.h5"
    out = snakemake(tmp_path, target, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    recorded = read_sequence(tmp_path / target).provenance["source_file"]  # absolute, or relative to the work folder
    assert (tmp_path / recorded).resolve() == Path(source).resolve()
    assert not [p for p in tmp_path.rglob("marker*")], "a config value ran as shell code"
