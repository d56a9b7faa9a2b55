"""The package's import structure: every module imports on its own, in any order, without cycles.

Layers follow the pipeline (``biped_pin._LAYERS``, the one place the order is written); a module
imports only from its own layer or the ones before it. The graph is read from the source: every
``import``, at module level, inside a function or under ``if TYPE_CHECKING:`` (a type-only
dependency is a dependency: it goes through a protocol or moves down a layer), so neither a lazy
nor a type-only import can hide a cycle or an upward dependency.
"""

from __future__ import annotations

import ast
import pkgutil
import random
import re
import subprocess
import sys
from pathlib import Path

import pytest

import biped_pin

PACKAGE = Path(biped_pin.__file__).resolve().parent

ROOT = PACKAGE.parent

#: The layers in pipeline order; a module belongs to the first prefix it starts with.
LAYERS = biped_pin._LAYERS

#: The subpackages' names in layer order (the base layer is modules, not a subpackage).
SUBPACKAGES = [prefixes[0].removeprefix("biped_pin.") for prefixes in LAYERS[1:]]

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


def _imports(module: str, known: set[str]) -> set[str]:
    """biped_pin modules that ``module`` imports (resolved to modules, not names)."""
    return _imports_in(_path(module).read_text(encoding="utf-8"), module, known)


def _imports_in(source: str, module: str, known: set[str]) -> set[str]:
    """biped_pin modules imported anywhere in ``source`` (module level, functions, TYPE_CHECKING blocks)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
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


def test_type_only_and_function_level_imports_are_counted():
    source = (
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n"
        "    from biped_pin.app.report import report_markdown\n"
        "def f():\n"
        "    import biped_pin.studies.engine\n"
        "    from biped_pin.model import robot\n"
    )
    known = {"biped_pin.app.report", "biped_pin.studies.engine", "biped_pin.model", "biped_pin.model.robot"}
    found = _imports_in(source, "biped_pin.errors", known)
    assert found == {"biped_pin.app.report", "biped_pin.studies.engine", "biped_pin.model.robot"}


def _quoted_order(text: str, pattern: str) -> list[str]:
    """The subpackage names in ``text`` matched by ``pattern``, in order of first appearance."""
    names = [m for m in re.findall(pattern, text) if m in SUBPACKAGES]
    return list(dict.fromkeys(names))


@pytest.mark.parametrize(
    ("where", "pattern"),
    [
        ("biped_pin/__init__.py docstring", r":mod:`biped_pin\.(\w+)`"),
        ("README.md, Layout", r"`(\w+)/`"),
        ("docs/index.md, the pipeline table", r"^\| `(\w+)/` \|"),
    ],
)
def test_the_layer_order_is_quoted_as_written(where: str, pattern: str):
    """The docstring and the docs list every subpackage, in ``_LAYERS``' order."""
    if where.startswith("biped_pin/"):
        text = biped_pin.__doc__ or ""
    elif where.startswith("README"):
        text = (ROOT / "README.md").read_text().split("## Layout", 1)[1].split("\n## ", 1)[0]
    else:
        text = (ROOT / "docs" / "index.md").read_text()
    assert _quoted_order(text, re.compile(pattern, re.M)) == SUBPACKAGES, f"{where}: the layers in another order"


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


#: Modules allowed over MAX_MODULE_LINES, with why.
LONG_MODULES: dict[str, str] = {}

#: Functions allowed over MAX_FUNCTION_LINES, with why.
LONG_FUNCTIONS: dict[str, str] = {
    # scipy's DOP853 loop transcribed whole so that it reads side by side with scipy's source
    # (see the module's docstring); split, it would pass a dozen work arrays around.
    "walking/kernel_dop853.py:_phase": "the DOP853 transcription",
}

MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80


def _sizes() -> tuple[dict[str, int], dict[str, int]]:
    """(lines of each module, lines of each function: def to its last line, docstring included)."""
    modules: dict[str, int] = {}
    functions: dict[str, int] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        name = path.relative_to(PACKAGE).as_posix()
        source = path.read_text(encoding="utf-8")
        modules[name] = len(source.splitlines())
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno is not None:
                functions[f"{name}:{node.name}"] = max(
                    functions.get(f"{name}:{node.name}", 0), node.end_lineno - node.lineno + 1
                )
    return modules, functions


def test_modules_and_functions_stay_under_the_size_rule():
    modules, functions = _sizes()
    long_modules = {n: k for n, k in modules.items() if k > MAX_MODULE_LINES and n not in LONG_MODULES}
    long_functions = {n: k for n, k in functions.items() if k > MAX_FUNCTION_LINES and n not in LONG_FUNCTIONS}
    assert long_modules == {}, f"split these modules by concept (<= {MAX_MODULE_LINES} lines)"
    assert long_functions == {}, f"split these functions (<= {MAX_FUNCTION_LINES} lines)"
    # Every exception is still needed (a stale one would hide the next long module or function).
    assert {n for n in LONG_MODULES if modules.get(n, 0) <= MAX_MODULE_LINES} == set()
    assert {n for n in LONG_FUNCTIONS if functions.get(n, 0) <= MAX_FUNCTION_LINES} == set()
