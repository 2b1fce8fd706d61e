"""The layers of docs/architecture.md: arrows only point down.

C++ core -> bindings (``rpdhmm._core``) -> library (``rpdhmm.*``) ->
experiments (``rpdhmm.experiments``) and the command line (``rpdhmm.cli``).
The import graph is read from the source (every ``import``, also those inside
functions, which run later but still make a loop), and every module is
imported on its own in a fresh interpreter.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

import rpdhmm

PACKAGE = Path(rpdhmm.__file__).parent
#: the top layer: may import the library and the experiments, nothing imports it
TOP = ("rpdhmm.cli", "rpdhmm.__main__")
WING = "rpdhmm.experiments"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
#: every importable name of the package, the compiled ``_core`` included
KNOWN = set(MODULES) | {"rpdhmm._core"}


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _imports(name: str) -> set[str]:
    """The modules of the package that ``name`` imports anywhere in its source."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    base = name if _is_package(name) else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                module = ".".join(anchor + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            # "from pkg import sub" imports the submodule, "from pkg import name" the package
            targets = [f"{module}.{a.name}" if f"{module}.{a.name}" in KNOWN else module
                       for a in node.names]
        else:
            continue
        found |= {t for t in targets if t in KNOWN and t != name}
    return found


GRAPH = {name: _imports(name) for name in MODULES} | {"rpdhmm._core": set()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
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
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_graph_is_read():
    # the reader finds the edges it must find (a broken reader would pass the rest)
    assert "rpdhmm._core" in GRAPH["rpdhmm.generator"]
    assert "rpdhmm.model" in GRAPH["rpdhmm"]
    assert "rpdhmm.experiments.demonstrator" in GRAPH["rpdhmm.experiments.paper"]
    assert "rpdhmm.learner" in GRAPH["rpdhmm.experiments.paper"]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_loop():
    assert _cycles(GRAPH) == []


def test_the_library_does_not_import_the_experiments_or_the_command_line():
    wrong = {name: sorted(t for t in targets if t == WING or t.startswith(WING + ".")
                          or t in TOP)
             for name, targets in GRAPH.items()
             if not (name == WING or name.startswith(WING + ".") or name in TOP)}
    assert {k: v for k, v in wrong.items() if v} == {}


def test_nothing_imports_the_command_line():
    assert {name: sorted(t & set(TOP)) for name, t in GRAPH.items()
            if t & set(TOP) and name not in TOP} == {}


def test_import_rpdhmm_loads_neither_the_experiments_nor_the_robot():
    code = ("import sys, rpdhmm; print(sorted(m for m in sys.modules if m.startswith("
            "('rpdhmm.experiments', 'rpdhmm.robot', 'rpdhmm.plotting', 'rpdhmm.cli', "
            "'matplotlib', 'pinocchio'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "PYTHONWARNINGS": "error"})
    assert out.stdout.strip() == "[]"


def test_the_robot_and_the_report_do_not_load_the_simulator():
    """MuJoCo is the [sim] extra's: importing rpdhmm, rpdhmm.robot, its world
    and measures, the report or the command line never loads it."""
    pytest.importorskip("pinocchio")
    code = ("import sys, rpdhmm, rpdhmm.robot, rpdhmm.robot.world, rpdhmm.cli, "
            "rpdhmm.experiments.report, rpdhmm.experiments.execution; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('mujoco', 'imageio', 'imageio_ffmpeg') or m == 'rpdhmm.robot.sim'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "PYTHONWARNINGS": "error"})
    assert out.stdout.strip() == "[]"


def _optional_missing(name: str) -> str | None:
    needs = {"rpdhmm.robot.sim": "mujoco", "rpdhmm.robot": "pinocchio",
             "rpdhmm.experiments.baselines": None}
    for prefix, module in needs.items():
        if module and (name == prefix or name.startswith(prefix + ".")):
            import importlib.util

            if importlib.util.find_spec(module) is None:
                return module
            if prefix == "rpdhmm.robot.sim" and importlib.util.find_spec("pinocchio") is None:
                return "pinocchio"
    return None


@pytest.mark.parametrize("name", sorted(n for n in MODULES if n != "rpdhmm.__main__"))
def test_every_module_imports_on_its_own(name):
    missing = _optional_missing(name)
    if missing:
        pytest.skip(f"{name} needs {missing}")
    out = subprocess.run([sys.executable, "-W", "error::DeprecationWarning", "-c",
                          f"import {name}"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]


# the old flat modules and where each went (the experiment run is now "paper")
MOVED = {f"rpdhmm.{old}": f"rpdhmm.experiments.{old if new is None else new}"
         for old, new in [("demonstrator", None), ("experiment", "paper"), ("harness", None),
                          ("baselines", None), ("external", None), ("report", None),
                          ("figures", None)]}


@pytest.mark.parametrize("old", sorted(MOVED))
def test_a_moved_module_imports_under_its_old_name_with_a_warning(old):
    new = MOVED[old]
    code = (
        "import importlib, warnings\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        f"    import {old} as alias\n"
        f"new = importlib.import_module({new!r})\n"
        "assert alias is new, (alias, new)\n"
        f"assert new.__spec__.name == {new!r}, new.__spec__\n"
        "msgs = [(x.category.__name__, str(x.message), x.filename) for x in w]\n"
        "print(msgs)\n"
        "assert [m[0] for m in msgs] == ['DeprecationWarning'], msgs\n"
        f"assert {new!r} in msgs[0][1] and msgs[0][2] == '<string>', msgs\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]


@pytest.mark.parametrize("name", ["NATURAL_FRAME", "TABLE_I", "VERBS", "Demonstrator",
                                  "Experiment", "make_experiment"])
def test_the_demonstrators_names_on_the_package_face_warn(name):
    from rpdhmm.experiments import demonstrator

    with pytest.warns(DeprecationWarning, match=f"rpdhmm.experiments.demonstrator.{name}") as w:
        value = getattr(rpdhmm, name)
    assert value is getattr(demonstrator, name)
    assert w[0].filename == __file__


def test_an_unknown_name_is_still_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        rpdhmm.no_such_name  # noqa: B018


@pytest.mark.parametrize("statement", ["from rpdhmm import TABLE_I",
                                       "from rpdhmm.robot import plot_joints",
                                       "import rpdhmm.robot as r; r.plot_tool_path",
                                       "from rpdhmm import harness"])
def test_a_moved_name_warns_once_at_the_users_line(statement):
    if "robot" in statement:
        pytest.importorskip("pinocchio")
    code = ("import warnings\n"
            "with warnings.catch_warnings(record=True) as w:\n"
            "    warnings.simplefilter('always')\n"
            f"    {statement}\n"
            "print([(x.category.__name__, x.filename, x.lineno) for x in w])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[('DeprecationWarning', '<string>', 4)]"
