"""The package's import structure: every module imports on its own, in any order, without cycles.

Layers follow the pipeline; a module imports only from its own layer or the ones before it.
The graph is read from the source (every ``import``, at module level or inside a function,
except ``if TYPE_CHECKING:`` blocks), so a lazy import cannot hide a cycle.
"""

from __future__ import annotations

import ast
import pkgutil
import random
import subprocess
import sys
from pathlib import Path

import pytest

import biped_pin

PACKAGE = Path(biped_pin.__file__).resolve().parent

#: The layers in pipeline order; a module belongs to the first prefix it starts with.
LAYERS: tuple[tuple[str, ...], ...] = (
    (
        "biped_pin.conventions",
        "biped_pin.errors",
        "biped_pin.paper",
        "biped_pin._common",
        "biped_pin.output",
        "biped_pin.scratch",
        "biped_pin.ranges",
        "biped_pin._checks",
    ),
    ("biped_pin.mechanism",),
    ("biped_pin.model",),
    ("biped_pin.dynamics",),
    ("biped_pin.walking",),
    ("biped_pin.stability",),
    ("biped_pin.optimization",),
    ("biped_pin.io",),
    ("biped_pin.studies",),
    ("biped_pin.app",),
)

#: Lazy upward imports that are deliberate (importer, imported, why).
ALLOWED_UPWARD: frozenset[tuple[str, str]] = frozenset(
    {
        # SynthesisResult.plot(): a frozen result with a lazy .plot() keeps drawing out of the
        # analysis (math is pure; I/O and drawing at the edges); matplotlib is imported only when a figure is asked for.
        ("biped_pin.mechanism.synthesis_result", "biped_pin.app.figures"),
    }
)


def _modules() -> list[str]:
    names = ["biped_pin"]
    for info in pkgutil.walk_packages([str(PACKAGE)], prefix="biped_pin."):
        names.append(info.name)
    return sorted(names)


def _path(module: str) -> Path:
    rel = Path(*module.split(".")[1:])
    package = PACKAGE / rel / "__init__.py"
    return package if package.exists() else (PACKAGE / rel).with_suffix(".py")


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(module: str, known: set[str]) -> set[str]:
    """biped_pin modules that ``module`` imports (resolved to modules, not names)."""
    tree = ast.parse(_path(module).read_text(encoding="utf-8"))
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and _is_type_checking(node):
            skip.update(id(n) for n in ast.walk(node))
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("biped_pin"))
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{module}: relative import (use absolute biped_pin.* imports)"
            if node.module is None or not node.module.startswith("biped_pin"):
                continue
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                found.add(sub if sub in known else node.module)
    return {m for m in found if m != module and m != "biped_pin"}


def _graph() -> dict[str, set[str]]:
    known = set(_modules())
    return {m: _imports(m, known) for m in known if m != "biped_pin"}


def _layer(module: str) -> int:
    for k, prefixes in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return k
    raise AssertionError(f"{module} is in no layer: add it to LAYERS")


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_cycle_finder_finds_a_cycle():
    assert _find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_import_graph_has_no_cycle():
    graph = _graph()
    assert len(graph) > 30
    cycle = _find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_imports_go_only_downwards():
    upward = [
        (m, dep)
        for m, deps in _graph().items()
        for dep in deps
        if _layer(dep) > _layer(m) and (m, dep) not in ALLOWED_UPWARD
    ]
    assert not upward, f"imports from a later layer: {sorted(upward)}"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_module_imports_alone_in_a_random_order(seed):
    """A fresh interpreter imports every module, shuffled; a hidden cycle would fail one import."""
    names = _modules()
    random.Random(seed).shuffle(names)
    code = "import importlib, sys\nfor name in sys.argv[1:]:\n    importlib.import_module(name)\n"
    result = subprocess.run([sys.executable, "-c", code, *names], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f"order {names}:\n{result.stderr[-2000:]}"


def test_import_biped_pin_stays_light():
    """``import biped_pin`` loads neither Pinocchio nor SciPy nor matplotlib; the API resolves lazily."""
    code = (
        "import sys, biped_pin\n"
        "heavy = [m for m in ('pinocchio', 'scipy', 'matplotlib', 'meshcat') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "missing = [n for n in biped_pin.__all__ if getattr(biped_pin, n, None) is None]\n"
        "assert not missing, missing\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
