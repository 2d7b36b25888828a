"""The layers of docs/architecture.md, checked on the source: who may import whom, no cycles.

The import graph is read with ``ast`` from every module under ``grip/`` (module-level, function-level
and ``TYPE_CHECKING`` imports alike: each is a dependency). A module's layer is its package's.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "grip"

# package -> layer (docs/architecture.md); a package may import only its own layer or lower ones.
LAYERS = {
    "grip": 0, "grip.files": 0, "grip.paths": 0, "grip.runtime": 0, "grip.lazy": 0,
    "grip.geometry": 0, "grip.mesh": 0,
    "grip.body": 1,
    "grip.data": 2,
    "grip.sensors": 3, "grip.models": 3, "grip.metrics": 3,
    "grip.inference": 4, "grip.physics": 4, "grip.render": 4, "grip.export": 4,
    "grip.evaluate": 5, "grip.train": 5, "grip.synth": 5, "grip.transfer": 5, "grip.retarget": 5,
    "grip.workflow": 6, "grip.demo": 6, "grip.cli": 6,
}  # fmt: skip
# Pairs inside one layer that must stay apart (the issue that introduced them names why).
FORBIDDEN = [
    ("grip.inference", "grip.train"),  # inference runs without the training code
    ("grip.evaluate", "grip.train"),
    ("grip.train", "grip.inference"),
    ("grip.physics", "grip.synth"),  # the physics stage owns its code
    ("grip.physics", "grip.evaluate"),
    ("grip.physics", "grip.inference"),
    ("grip.render", "grip.inference"),
]


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> list[tuple[str, bool]]:
    """(imported grip module, whether the import sits inside a function) for one source file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    inside: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            inside |= {id(sub) for sub in ast.walk(node) if isinstance(sub, (ast.Import, ast.ImportFrom))}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                names = [".".join([*base, node.module] if node.module else base)]
            else:
                names = [node.module or ""]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            continue
        found += [(name, id(node) in inside) for name in names if name == "grip" or name.startswith("grip.")]
    return found


def _package(module: str) -> str:
    """The layered unit a module belongs to: ``grip.x`` for ``grip.x.y...``."""
    return ".".join(module.split(".")[:2])


GRAPH = {_module_name(p): _imports(p) for p in sorted(ROOT.rglob("*.py"))}


def test_every_package_has_a_layer() -> None:
    unknown = sorted({_package(m) for m in GRAPH} - set(LAYERS))
    assert not unknown, f"packages missing from LAYERS and docs/architecture.md: {unknown}"


def test_imports_run_down_the_layers() -> None:
    upward = [
        f"{module} -> {target}"
        for module, targets in GRAPH.items()
        for target, _ in targets
        if LAYERS[_package(target)] > LAYERS[_package(module)]
    ]
    assert not upward, "imports that run up the layers:\n" + "\n".join(upward)


@pytest.mark.parametrize(("importer", "imported"), FORBIDDEN)
def test_forbidden_pairs(importer: str, imported: str) -> None:
    bad = [
        f"{m} -> {t}" for m, ts in GRAPH.items() for t, _ in ts if (_package(m), _package(t)) == (importer, imported)
    ]
    assert not bad, "\n".join(bad)


def _cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """One cycle of a directed graph as a list of nodes, None when it has none (iterative DFS)."""
    state: dict[str, int] = {}
    for start in edges:
        if start in state:
            continue
        stack = [(start, iter(sorted(edges.get(start, ()))))]
        path = [start]
        state[start] = 1
        while stack:
            node, children = stack[-1]
            child = next(children, None)
            if child is None:
                stack.pop()
                path.pop()
                state[node] = 2
            elif state.get(child) == 1:
                return [*path[path.index(child) :], child]
            elif child not in state:
                state[child] = 1
                path.append(child)
                stack.append((child, iter(sorted(edges.get(child, ())))))
    return None


def test_cycle_finder_finds_a_cycle() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_no_package_cycles() -> None:
    edges: dict[str, set[str]] = {}
    for module, targets in GRAPH.items():
        for target, _ in targets:
            if _package(target) != _package(module):
                edges.setdefault(_package(module), set()).add(_package(target))
    assert _cycle(edges) is None, f"packages import each other: {_cycle(edges)}"


def test_no_module_cycles() -> None:
    """Module-level imports only (a package's ``__init__`` importing its submodules is not a cycle)."""
    edges: dict[str, set[str]] = {}
    for module, targets in GRAPH.items():
        for target, in_function in targets:
            if not in_function and target != module and not module.startswith(target + "."):
                edges.setdefault(module, set()).add(target)
    assert _cycle(edges) is None, f"modules import each other: {_cycle(edges)}"


# (library module, what it imports inside a function): the only ones allowed, each with its reason.
LAZY_EXEMPT = {
    ("grip/__init__.py", "importlib.metadata"): "__version__ on first access: 0.1-0.2 s of every start-up",
    ("grip/body/anny_backend.py", "warp"): "warp and anny read their cache folders at import (set first)",
    ("grip/body/anny_backend.py", "anny"): "and anny's import costs seconds; paid by jobs that build a body",
    ("grip/body/smplx_backend.py", "smplx"): "the optional SMPL-X backend's library, loaded only for it",
    ("grip/geometry/distance.py", "grip.geometry"): "warp kernels: compiled on first query (cache folder first)",
}


def _imported(node: ast.Import | ast.ImportFrom) -> str:
    return node.module or "" if isinstance(node, ast.ImportFrom) else node.names[0].name


def test_function_level_imports_only_in_cli_modules() -> None:
    """Library code states its dependencies at the top; only ``cli.py`` parsers import on use (start-up)."""
    lines = []
    for path in sorted(ROOT.rglob("*.py")):
        name = str(path.relative_to(ROOT.parent))
        if path.name == "cli.py" or name in LAZY_EXEMPT:
            continue
        tree = ast.parse(path.read_text())
        lines += [
            f"{name}:{sub.lineno}"
            for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            for sub in ast.walk(node)
            if isinstance(sub, (ast.Import, ast.ImportFrom)) and (name, _imported(sub)) not in LAZY_EXEMPT
        ]
    assert not lines, f"{len(lines)} function-level imports outside cli.py: " + ", ".join(lines)
