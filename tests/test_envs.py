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


def test_every_imported_third_party_package_is_pinned():
    """A module that grip, bench or tests import must come from a distribution pinned in requirements.txt."""
    import ast
    import importlib.metadata as md
    import sys

    modules = set()
    for folder in ("grip", "bench", "tests"):
        for path in (ROOT / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    modules |= {a.name.split(".")[0] for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    modules.add(node.module.split(".")[0])
    ours = {"grip", "bench", "tests", "__future__"}
    third = sorted(m for m in modules if m not in sys.stdlib_module_names and m not in ours)
    distributions = md.packages_distributions() | {"manifold3d": ["manifold3d"]}  # a bare .so module
    pins = {name.lower() for name in _pins((ROOT / "envs" / "requirements.txt").read_text().splitlines())}
    missing = {m: distributions.get(m) for m in third if not {d.lower() for d in distributions.get(m, [])} & pins}
    assert not missing, f"imported but not pinned in envs/requirements.txt: {missing}"
