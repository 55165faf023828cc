"""Every module of ``fesrl`` imports, and no two modules import each other, directly or through others.

Imports are read from the source with ``ast``, including those inside functions and under ``TYPE_CHECKING``: a
cycle hidden in a function is still a cycle in the design.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

import fesrl

PACKAGE_DIR = Path(fesrl.__file__).parent
OPTIONAL = {"fesrl.real_session": "termios", "fesrl.session_devices": "termios"}
"""Modules that need a platform feature, by the module they need (skipped where it is missing)."""


def module_files() -> dict[str, tuple[Path, bool]]:
    """``{module name: (file, is a package)}`` for every ``.py`` file under ``fesrl/``."""
    modules = {}
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        modules[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return modules


MODULES = module_files()


def imported_modules(name: str) -> set[str]:
    """The ``fesrl`` modules that module ``name`` imports anywhere in its source."""
    path, is_package = MODULES[name]
    package = name if is_package else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            for alias in node.names:
                submodule = f"{base}.{alias.name}"
                found.add(submodule if submodule in MODULES else base)
    return {m for m in found if m in MODULES and m != name}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` as a path ``[a, b, ..., a]``, or ``None`` (depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: finished
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for child in sorted(graph[node]):
            if state.get(child) == 1:
                return [*path[path.index(child) :], child]
            if child not in state and (cycle := visit(child)) is not None:
                return cycle
        path.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start)) is not None:
            return cycle
    return None


def test_no_import_cycle() -> None:
    graph = {name: imported_modules(name) for name in MODULES}
    assert sum(map(len, graph.values())) > 50  # the parser found the imports
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_find_cycle_finds_one() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


@pytest.mark.parametrize("name", sorted(MODULES))
def test_module_imports(name: str) -> None:
    if name in OPTIONAL:
        pytest.importorskip(OPTIONAL[name])
    importlib.import_module(name)


LAYER_RULES = [
    ("fesrl.physiology", ("fesrl.physiology",)),
    ("fesrl.control", ("fesrl.control", "fesrl.envs", "fesrl.physiology", "fesrl.plants.base", "fesrl.stim",
                       "fesrl.measures", "fesrl.atomic_io", "fesrl.packaged_config")),
    ("fesrl.eval.metrics", ("fesrl.measures",)),
    ("fesrl.eval.run_collection", ("fesrl.logging.run_record",)),
    ("fesrl.envs", ("fesrl.envs", "fesrl.physiology", "fesrl.plants", "fesrl.stim", "fesrl.measures", "fesrl.atomic_io",
                    "fesrl.packaged_config", "fesrl.sensors")),
    ("fesrl.eval", ("fesrl.eval", "fesrl.measures", "fesrl.logging", "fesrl.atomic_io", "fesrl.packaged_config",
                    "fesrl.envs", "fesrl.control", "fesrl.physiology", "fesrl.config", "fesrl.runs")),
]  # fmt: skip
"""(package, the only ``fesrl`` modules its modules may import): the layer breaks that were fixed stay fixed. The
envs never run a controller (``fesrl.control``); the evaluation reads runs and never builds a plant or a person
(``fesrl.plants``): what it compares with comes from the run's own files."""


@pytest.mark.parametrize(("package", "allowed"), LAYER_RULES)
def test_layers_import_only_what_they_may(package: str, allowed: tuple[str, ...]) -> None:
    members = [name for name in MODULES if name == package or name.startswith(package + ".")]
    assert members
    for name in members:
        bad = {m for m in imported_modules(name) if not any(m == a or m.startswith(a + ".") for a in allowed)}
        assert not bad, f"{name} imports {sorted(bad)}"


def test_the_pure_sensor_codecs_need_no_pyserial() -> None:
    import subprocess
    import sys

    code = "import sys, fesrl.sensors.bno055_protocol, fesrl.sensors.elbow_angle; print('serial' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout == "False\n"


def test_expand_sweep_is_the_basic_sweepers_product() -> None:
    from fesrl.eval.run_collection import expand_sweep

    assert expand_sweep(["seed=0,1", "controller=pid,sac_gru", "scenario=vertical"]) == [
        ["seed=0", "controller=pid", "scenario=vertical"], ["seed=0", "controller=sac_gru", "scenario=vertical"],
        ["seed=1", "controller=pid", "scenario=vertical"], ["seed=1", "controller=sac_gru", "scenario=vertical"],
    ]  # fmt: skip
    assert expand_sweep(["seed=range(2)", "a='b,c'"]) == [["seed=0", "a='b,c'"], ["seed=1", "a='b,c'"]]
