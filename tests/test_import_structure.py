"""The package's import structure: one way up through the layers, no circle, no privates.

Every ``import`` and ``from ... import`` statement of ``hri_env`` counts, deferred ones
inside functions and ``TYPE_CHECKING`` blocks included: a circle broken only by deferring
an import is still a circle.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest

PACKAGE_DIR = Path(__file__).resolve().parents[1] / "hri_env"

LAYERS: dict[str, int] = {
    **dict.fromkeys(
        [
            "keypoints",
            "arrays",
            "config",
            "geometry",
            "distance_kernel",
            "tolerances",
            "observation",
            "observation_kernel",
            "type_aliases",
            "resources",
            "presets",
            "fileio",
        ],
        0,
    ),
    "standard": 1,
    "cell": 2,
    **dict.fromkeys(["robot", "human", "perception", "model_file"], 3),
    **dict.fromkeys(["sim", "safety"], 4),
    **dict.fromkeys(["envs", "policies"], 5),
    **dict.fromkeys(["bench", "hardware", "training"], 6),
    **dict.fromkeys(["commands", "cli"], 7),
}
"""docs/architecture.md's layers L0-L7: a module imports its own layer and those below."""


def _modules() -> dict[str, tuple[Path, bool]]:
    """Module name -> (file, is a package's ``__init__``)."""
    modules = {}
    for path in PACKAGE_DIR.rglob("*.py"):
        if path.name.endswith("_pb2.py"):
            continue
        parts = list(path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        modules[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return modules


MODULES = _modules()


def _absolute(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _owner(name: str) -> str | None:
    """The hri_env module a dotted name lies in (itself, or the module that defines it)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports() -> tuple[dict[str, set[str]], list[tuple[str, str, str]]]:
    """Per module the hri_env modules it imports; and every (importer, source, private name)."""
    edges: dict[str, set[str]] = defaultdict(set)
    private: list[tuple[str, str, str]] = []
    for module, (path, is_package) in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                source = _absolute(module, is_package, node)
                for alias in node.names:
                    submodule = f"{source}.{alias.name}"
                    targets.append(submodule if submodule in MODULES else source)
                    is_private = alias.name.startswith("_") and not alias.name.startswith("__")
                    if is_private and source.startswith("hri_env") and submodule not in MODULES:
                        private.append((module, source, alias.name))
            for target in targets:
                owner = _owner(target) if target.startswith("hri_env") else None
                if owner is not None and owner != module:
                    edges[module].add(owner)
    return edges, private


EDGES, PRIVATE = _imports()


def _layer(module: str) -> int | None:
    parts = module.split(".")
    return LAYERS.get(parts[1]) if len(parts) > 1 else None


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(set(edges).union(*edges.values())):
        if v not in index:
            visit(v)
    return found


def test_the_walk_sees_the_imports_it_should():
    """Guards the walker itself: known edges, deferred imports included."""
    assert "hri_env.human.scripted.variants" in EDGES["hri_env.human.scripted.operator"]
    assert "hri_env.sim.render" in EDGES["hri_env.envs.cell_env"]  # deferred, in render()
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_circle_between_modules():
    assert _cycles(EDGES) == []


def test_no_private_name_is_imported_from_another_module():
    assert PRIVATE == []


def test_every_subpackage_has_a_layer():
    assert {m.split(".")[1] for m in MODULES if "." in m} <= set(LAYERS)


def test_lower_layers_never_import_higher_ones():
    upward = []
    for module, targets in sorted(EDGES.items()):
        for target in sorted(targets):
            here, there = _layer(module), _layer(target)
            if here is not None and there is not None and there > here:
                upward.append(f"{module} -> {target}")
    assert upward == []


@pytest.mark.parametrize(
    ("module", "forbidden"),
    [
        ("hri_env.policies", ("hri_env.human", "hri_env.sim", "hri_env.envs")),
        ("hri_env.model_file", ("hri_env.human", "hri_env.policies")),
        ("hri_env.human", ("hri_env.policies", "hri_env.sim", "torch", "stable_baselines3")),
    ],
)
def test_importing_a_package_loads_nothing_of_the_layers_it_does_not_need(module, forbidden):
    code = f"import sys, {module}\nprint('\\n'.join(sorted(sys.modules)))\n"
    loaded = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    assert [m for m in loaded if m.startswith(forbidden)] == []
