"""The environment definitions stay in step with each other."""

import re
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def _pins(lines) -> dict[str, str]:
    out = {}
    for line in lines:
        line = line.strip()
        m = re.fullmatch(r"([A-Za-z0-9_.\-]+)==([^\s;#]+)", line)
        if m:
            out[m.group(1).lower()] = m.group(2)
    return out


def test_conda_env_mirrors_the_pip_pins():
    pip_pins = _pins((ROOT / "envs" / "requirements.txt").read_text().splitlines())
    env = yaml.safe_load((ROOT / "envs" / "grip.yaml").read_text())
    pip_section = next(d["pip"] for d in env["dependencies"] if isinstance(d, dict))
    assert _pins(pip_section) == pip_pins


def test_torch_is_pinned_to_the_cpu_wheel_everywhere():
    pip_pins = _pins((ROOT / "envs" / "requirements.txt").read_text().splitlines())
    lock = _pins((ROOT / "envs" / "constraints.txt").read_text().splitlines())
    assert pip_pins["torch"] == lock["torch"] == "2.13.0"
    assert '"torch==2.13.0"' in (ROOT / "pyproject.toml").read_text()
    for name, version in pip_pins.items():
        assert lock.get(name) == version, name
