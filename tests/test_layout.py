"""The core's layout: no module imports another that imports it back, and the stage folders'
imports flow one way down the flow (docs/architecture.md). Read from the sources, so the
check covers imports inside functions (the lazy ones) as well as the top-level ones; imports
under ``if TYPE_CHECKING:`` are annotations only and are left out."""

from __future__ import annotations

import ast
from pathlib import Path

import rxr_bench

ROOT = Path(rxr_bench.__file__).parent

ORCHESTRATION = ("runner", "sweep", "cli", "cli_results")
"""The modules that run the stages: no stage folder imports them."""

LOWER_STAGES_NEVER_IMPORT = {
    "rxr_bench.envs": ("training", "evaluation", "results", *ORCHESTRATION),
    "rxr_bench.evaluation": ("training", "results", *ORCHESTRATION),
    "rxr_bench.training": ("results", *ORCHESTRATION),
    "rxr_bench.results": ("training", *ORCHESTRATION),
}
"""Each stage folder and the core modules or folders it must not import directly."""


def _modules() -> dict[str, Path]:
    modules = {}
    for path in ROOT.rglob("*.py"):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        modules[".".join(parts)] = path
    return modules


def _type_checking_only(tree: ast.AST) -> set[int]:
    """Line numbers of statements inside ``if TYPE_CHECKING:`` blocks."""
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            for statement in node.body:
                lines.update(range(statement.lineno, (statement.end_lineno or 0) + 1))
    return lines


def import_graph() -> dict[str, set[str]]:
    """Every core module and the core modules it imports (``from a.b import c`` counts as
    importing ``a.b.c`` when that is a module, else ``a.b``)."""
    modules = _modules()

    def owner(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for module, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        skip = _type_checking_only(tree)
        imported: set[str | None] = set()
        for node in ast.walk(tree):
            if getattr(node, "lineno", None) in skip:
                continue
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                for alias in node.names:
                    full = f"{node.module}.{alias.name}"
                    imported.add(full if full in modules else owner(node.module))
            elif isinstance(node, ast.Import):
                imported.update(owner(alias.name) for alias in node.names)
        graph[module] = {m for m in imported if m is not None and m != module}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_cycle_finder_finds_a_planted_circle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_core_module_imports_one_that_imports_it_back() -> None:
    assert cycles(import_graph()) == []


def test_stage_folders_import_down_the_flow_only() -> None:
    graph = import_graph()
    assert set(LOWER_STAGES_NEVER_IMPORT) <= set(graph), "a stage folder is missing"
    wrong = []
    for stage, banned in LOWER_STAGES_NEVER_IMPORT.items():
        for module, imported in graph.items():
            if module != stage and not module.startswith(stage + "."):
                continue
            for target in imported:
                name = target.removeprefix("rxr_bench.")
                if name.split(".")[0] in banned:
                    wrong.append(f"{module} imports {target}")
    assert wrong == []
