"""The package's shape: no import circle between its modules (imports inside functions count
too: they are dependencies all the same), the pure core below the stages, and the public verbs."""

from __future__ import annotations

import ast
import functools
import importlib
from pathlib import Path

import pytest

import mmsqa

PACKAGE = Path(mmsqa.__file__).resolve().parent


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _nodes(tree: ast.AST):
    """Every node, except those under ``if TYPE_CHECKING:`` (names for annotations only)."""
    todo = [tree]
    while todo:
        node = todo.pop()
        if (
            isinstance(node, ast.If)
            and isinstance(node.test, ast.Name)
            and node.test.id == "TYPE_CHECKING"
        ):
            todo += node.orelse
            continue
        yield node
        todo += list(ast.iter_child_nodes(node))


@functools.cache  # the sources do not change while the tests run: parsed once
def import_graph() -> dict[str, frozenset[str]]:
    """mmsqa module -> the mmsqa modules it imports at run time (anywhere in it)."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps: set[str] = set()
        for node in _nodes(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                candidates = [f"{target}.{a.name}" for a in node.names] + [target]
            elif isinstance(node, ast.Import):
                candidates = [a.name for a in node.names]
            else:
                continue
            for c in candidates:
                if c in modules and c != name:
                    deps.add(c)
                    break
        graph[name] = frozenset(deps)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected group of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_no_import_circle():
    graph = import_graph()
    # the package's own __init__ re-exports the verbs: it is the top, not part of a circle
    graph = {k: {d for d in v if d != "mmsqa"} for k, v in graph.items() if k != "mmsqa"}
    assert _cycles(graph) == []


@pytest.mark.parametrize(
    "core, above",
    [
        (
            "mmsqa.adjustment.solve",
            ("mmsqa.runtime.parallel", "mmsqa.planes.extract", "mmsqa.project.mission"),
        ),
        (
            "mmsqa.adjustment.estimate",
            ("mmsqa.runtime.parallel", "mmsqa.project.mission", "mmsqa.pipeline"),
        ),
        ("mmsqa.core.georeference", ("mmsqa.project.mission", "mmsqa.runtime.pointstream")),
        (
            "mmsqa.planes.control",
            ("mmsqa.planes.extract", "mmsqa.planes.scan", "mmsqa.project.mission"),
        ),
    ],
)
def test_the_pure_core_does_not_reach_up(core, above):
    """The solver takes a ``map`` callable, not the executor; the adjustment takes trajectory,
    accuracy, calibration and tie planes, not a Mission; the model knows no stage."""
    graph = import_graph()
    seen, todo = set(), [core]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        todo += graph.get(m, ())
    assert not seen & set(above), sorted(seen & set(above))


def test_the_verbs_are_flat():
    for verb in (
        "load_mission",
        "segment",
        "extract_tie_planes",
        "adjust",
        "apply_corrections",
        "write_report",
        "run",
    ):
        assert callable(getattr(mmsqa, verb)), verb
    assert mmsqa.adjust.__module__ == "mmsqa.adjustment.stage"  # the verb, not the subpackage
    importlib.import_module("mmsqa.adjustment.estimate")  # importing the subpackage ...
    assert callable(mmsqa.adjust)  # ... does not rebind the verb


def test_the_top_level_holds_the_verbs_and_little_else():
    """One package per stage: at the top, besides __init__ and __main__, at most 8 modules."""
    top = [p.name for p in PACKAGE.glob("*.py") if p.name not in ("__init__.py", "__main__.py")]
    assert len(top) <= 8, sorted(top)


def test_no_module_is_longer_than_450_lines():
    long = {
        str(p.relative_to(PACKAGE)): n
        for p in PACKAGE.rglob("*.py")
        if (n := len(p.read_text().splitlines())) > 450
    }
    assert long == {}


def _reach(module: str, graph: dict[str, set[str]]) -> set[str]:
    """Every module ``module`` depends on, through others too (the package's own __init__,
    which re-exports the verbs and gives the version, is not followed)."""
    seen, todo = set(), [module]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo += [d for d in graph.get(m, ()) if d != "mmsqa"]
    return seen


def test_the_shared_model_imports_only_the_kernels_and_the_errors():
    graph = import_graph()
    for m in (m for m in graph if m.startswith("mmsqa.core.")):
        outside = {
            d
            for d in _reach(m, graph)
            if not d.startswith(("mmsqa.core.", "mmsqa.compiled")) and d != "mmsqa.errors"
        }
        assert outside == set(), (m, sorted(outside))


@pytest.mark.parametrize(
    "package",
    ["core", "io", "runtime", "project", "segmentation", "planes", "adjustment", "apply", "qa"],
)
def test_no_stage_reaches_up_to_the_report_the_pipeline_or_the_command_line(package):
    """A stage computes and returns data; writing the report, composing the stages and the
    command line are above it."""
    graph = import_graph()
    above = ("mmsqa.report", "mmsqa.pipeline", "mmsqa.cli")
    for m in (m for m in graph if m.startswith(f"mmsqa.{package}.")):
        up = sorted(d for d in _reach(m, graph) if d.startswith(above))
        assert up == [], (m, up)
