"""``grip synth`` configs are plain YAML: a python tag is refused in one line naming the file, never run."""

from __future__ import annotations

from pathlib import Path

import pytest

from grip.cli import main
from grip.synth.config import SynthConfigError, load_config, plan


def test_a_python_tag_is_one_line_naming_the_file_and_never_runs(tmp_path):
    marker = tmp_path / "ran"
    path = tmp_path / "evil.yaml"
    path.write_text(f'sequences: 2\nname: !!python/object/apply:os.system ["touch {marker}"]\n')
    with pytest.raises(SynthConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{path}: ")
    assert "python/object/apply:os.system" in message and "line 2" in message
    with pytest.raises(SystemExit) as exit_info:  # the command: the same line, no traceback
        main(["synth", str(path), "--out", str(tmp_path / "out"), "--no-progress"])
    assert exit_info.value.code == f"grip synth: {message}"
    assert not marker.exists() and not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("sequences: [1,\n", "line 2"),  # broken YAML: where it broke
        ("phenotype: 3\n", "TypeError"),  # a section that is not a mapping
        ("sequencs: 3\n", "unknown synth config keys"),
    ],
)
def test_other_bad_files_are_one_line_naming_the_file(tmp_path, text, match):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(SynthConfigError, match=match) as info:
        load_config(path)
    assert "\n" not in str(info.value) and str(info.value).startswith(f"{path}: ")


@pytest.mark.parametrize("path", sorted((Path(__file__).parents[1] / "config" / "synth").glob("*.yaml")), ids=str)
def test_every_shipped_synth_config_loads_and_plans(path):
    config = load_config(path)
    jobs = plan(config)
    assert len(jobs) == config.sequences - config.first_sequence
    kinds = {j.use_motion for j in jobs} | {j.finger_adjustment for j in jobs}
    assert kinds <= {"", *dict(config.use_motions), *dict(config.finger_adjustments)}
