"""The library's import graph, read from the source (nothing is imported): no circle, no Dagster below
``assets/``, no private name taken from another module.

The graph has an edge ``a -> b`` for every import statement in ``a`` naming ``b``, wherever the
statement stands (module level, inside a function, under ``TYPE_CHECKING``): a late import that
dodges a circle is still a circle. ``from p import x`` is an edge to ``p.x`` when that is a module
of the tree, else to ``p``.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "pipelines"
# The one way up from the library to the Dagster layer: ``ev-energy run`` starts the runner, late.
UPWARD_ALLOWED = {("pipelines.cli", "assets.runner")}


def module_name(path: Path) -> str:
    """``pipelines/ingest/build.py`` -> ``pipelines.ingest.build``; a package's ``__init__`` is the package."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def library_modules() -> dict[str, Path]:
    """Every module of the library, by dotted name."""
    return {module_name(p): p for p in sorted((ROOT / PACKAGE).rglob("*.py"))}


def imports(name: str, path: Path) -> Iterator[tuple[str, list[str], int]]:
    """(imported module, names taken from it, line) of every import statement of a module."""
    is_package = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, [], node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the module's package, one level up per extra dot
                pkg = name.split(".") if is_package else name.split(".")[:-1]
                pkg = pkg[: len(pkg) - (node.level - 1)]
                base = ".".join([*pkg, base] if base else pkg)
            yield base, [a.name for a in node.names], node.lineno


def graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Edges between library modules."""
    return graph_of(modules, prefixes=(PACKAGE + ".",))


def graph_of(
    modules: dict[str, Path], prefixes: tuple[str, ...] = ("pipelines.", "assets.")
) -> dict[str, set[str]]:
    """Edges between the given modules (imports of other modules under ``prefixes`` count too)."""
    out: dict[str, set[str]] = {m: set() for m in modules}
    for m, path in modules.items():
        for target, names, _ in imports(m, path):
            if target not in modules and not target.startswith(prefixes):
                continue
            subs = {f"{target}.{n}" for n in names if f"{target}.{n}" in modules}
            rest = [n for n in names if f"{target}.{n}" not in modules]
            out[m] |= subs
            if (rest or not names) and target in modules:
                out[m].add(target)
        out[m].discard(m)
    return out


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


MODULES = library_modules()


def test_the_graph_reader_sees_a_circle() -> None:
    """The checker itself: a circle through a late import is found."""
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_circle_in_the_library() -> None:
    assert cycles(graph(MODULES)) == []


def test_ingest_imports_run_one_way() -> None:
    """stage -> build -> discover -> formats.registry -> formats.<fmt> -> textio, frames, errors."""
    edges = graph(MODULES)
    ing = "pipelines.ingest."
    formats = {m for m in MODULES if m.startswith(ing + "formats.")}
    registry = ing + "formats.registry"
    bottom = {ing + "errors", ing + "frames", ing + "formats.textio"}
    for m in sorted(formats - {registry}):
        # a format module stands on the bottom layer only (candump and nmea also on their compiled scan
        # kernels)
        kernels = {ing + "formats.candump_scan", ing + "formats.nmea_scan"}
        assert edges[m] <= bottom | kernels, f"{m} imports {edges[m] - bottom}"
    assert edges[registry] <= formats | bottom, edges[registry] - formats - bottom
    assert edges[ing + "frames"] <= {ing + "errors"} and edges[ing + "errors"] == set()
    for m in (ing + "discover", ing + "build", ing + "build_can", ing + "config"):
        # the index and the day build reach the formats through the registry alone
        assert edges[m] & formats <= {registry}, f"{m} imports {edges[m] & formats - {registry}}"
    assert ing + "build" not in edges[ing + "discover"] and ing + "build_can" not in edges[ing + "discover"]


def test_no_import_circle_with_the_dagster_layer() -> None:
    """The library and the Dagster layer together: assets import pipelines, never the other way round
    (but for the CLI's late start of the runner, which is outside any circle)."""
    both = {**MODULES, **{module_name(p): p for p in sorted((ROOT / "assets").rglob("*.py"))}}
    edges = {m: {t for t in targets if t in both} for m, targets in graph_of(both).items()}
    assert cycles(edges) == []


def test_every_dagster_import_lives_in_assets() -> None:
    """One Dagster layer: every module that imports ``dagster`` is under ``assets/`` (tests aside)."""
    offenders = sorted(
        str(p.relative_to(ROOT))
        for p in ROOT.rglob("*.py")
        if not {"assets", "tests", "bench", ".venv"} & set(p.relative_to(ROOT).parts[:1])
        and any(t.split(".")[0] == "dagster" for t, _, _ in imports(module_name(p), p))
    )
    assert offenders == []


def test_no_dagster_and_no_assets_below_assets() -> None:
    offenders = [
        f"{m}:{line} imports {target}"
        for m, path in MODULES.items()
        for target, _, line in imports(m, path)
        if target.split(".")[0] in ("dagster", "assets") and (m, target) not in UPWARD_ALLOWED
    ]
    assert offenders == []


def test_no_private_name_taken_from_another_module() -> None:
    offenders = [
        f"{m}:{line} from {target} import {n}"
        for m, path in MODULES.items()
        for target, names, line in imports(m, path)
        if target.split(".")[0] == PACKAGE and target != m
        for n in names
        if n.startswith("_") and not n.startswith("__")
    ]
    assert offenders == []
