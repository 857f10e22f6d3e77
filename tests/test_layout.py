"""The package's import graph, read from its sources: no circles, no import up the layers.

Layers, lowest first (a module may import its own layer and those below):

0. ``engine_api``: the types every engine returns, boundary geometry;
1. ``pseudo`` and ``reference``: the engines (neither imports the other);
2. ``comparison._version``, ``comparison._common`` and ``comparison.paper``: the version, shared helpers, the paper's numbers;
3. ``comparison.measure``: what is measured from a snapshot or an event table;
4. ``comparison.runs``: the driver, run directories, engines and options, sweeps;
5. ``comparison.report``: analyses of runs, plots, the validation report;
6. ``comparison.bench``: benchmarks;
7. ``comparison`` itself and ``comparison.cli``: the public face on top.

Imports inside functions count (they are how heavy modules are loaded lazily, and they
are dependencies all the same); ``if TYPE_CHECKING:`` blocks do not.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("engine_api", "pseudo", "reference", "comparison")

LAYERS = (
    ("engine_api",),
    ("pseudo", "reference"),
    ("comparison._version", "comparison._common", "comparison.paper"),
    ("comparison.measure",),
    ("comparison.runs",),
    ("comparison.report",),
    ("comparison.bench",),
    ("comparison", "comparison.cli"),
)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for package in PACKAGES for p in (ROOT / package).rglob("*.py")}


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(path: Path, name: str, modules: set[str]) -> set[str]:
    """Project modules that ``name`` (the module at ``path``) imports."""
    tree = ast.parse(path.read_text(), filename=str(path))
    skipped: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and _is_type_checking(node):
            skipped.update(id(child) for stmt in node.body for child in ast.walk(stmt))
    is_package = path.name == "__init__.py"
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = name.split(".") if is_package else name.split(".")[:-1]
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            # "from pkg import mod" imports the submodule when there is one.
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                       for alias in node.names]
        else:
            continue
        for target in targets:
            module = target
            while module and module not in modules:
                module = module.rpartition(".")[0]
            if module and module != name:
                found.add(module)
    return found


def _layer(module: str) -> int:
    best, best_length = None, -1
    for rank, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best_length:
                best, best_length = rank, len(prefix)
    assert best is not None, f"{module} belongs to no layer: add it to LAYERS"
    return best


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    names = set(modules)
    return {name: _imports(path, name, names) for name, path in modules.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in sorted(graph[node]):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_the_import_graph_has_no_circle():
    assert _cycles(_graph()) == []


def test_no_module_imports_up_the_layers():
    upward = [f"{source} (layer {_layer(source)}) imports {target} (layer {_layer(target)})"
              for source, targets in sorted(_graph().items()) for target in sorted(targets)
              if _layer(target) > _layer(source)]
    assert upward == []


def test_the_engines_do_not_import_each_other():
    crossing = [(source, target) for source, targets in _graph().items() for target in targets
                if source.split(".")[0] in ("pseudo", "reference")
                and target.split(".")[0] in ("pseudo", "reference")
                and source.split(".")[0] != target.split(".")[0]]
    assert crossing == []


# The checker itself, on hand-made graphs: a circle and an upward import must be seen.
@pytest.mark.parametrize(("graph", "expected"), [
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}, [["a", "b", "c"]]),
    ({"a": {"b"}, "b": set()}, []),
])
def test_the_circle_finder_finds_circles(graph, expected):
    assert _cycles(graph) == expected


def test_layers_rank_subpackages_by_their_longest_prefix():
    assert _layer("comparison.cli") == 7
    assert _layer("comparison.measure.fits") == 3
    assert _layer("comparison.report.validate") == 5
    assert _layer("engine_api.space") == 0


def test_relative_and_from_imports_resolve_to_project_modules(tmp_path):
    modules = {"comparison.runs", "comparison.runs.io", "comparison.measure.fits",
               "comparison.measure", "comparison"}
    source = tmp_path / "fits.py"
    source.write_text("from comparison.runs import io\nfrom ..runs.io import x\nimport numpy\n"
                      "def f():\n    from comparison import measure\n")
    assert _imports(source, "comparison.measure.fits", modules) == {
        "comparison.runs.io", "comparison.measure"}
