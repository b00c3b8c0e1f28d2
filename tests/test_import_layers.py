"""Layers depend one way: the module import graph of a package has no cycle.

The graph is read from the source (``ast``), not from ``sys.modules``: every ``import`` and ``from ...
import`` counts, at module level, inside functions and under ``if TYPE_CHECKING:`` alike (a type-only import
back into the facade is still a layer depending on the one above it). ``from pkg import name`` is an edge
to ``pkg.name`` when that is a module, else to ``pkg``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules(package: str, root: Path = ROOT) -> dict[str, Path]:
    """Every module of ``package`` (dotted name; its sub-packages included) -> its file."""
    base = root.joinpath(*package.split("."))
    return {module_name(p, root): p for p in sorted(base.rglob("*.py"))}


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The modules of ``known`` that module ``name`` (file ``path``) imports, anywhere in the file."""
    is_pkg = path.name == "__init__.py"
    here = name.split(".") if is_pkg else name.split(".")[:-1]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in known else mod for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:  # `import a.b.c` of a package's module: the nearest known module
                t = t.rpartition(".")[0]
            if t and t != name:
                out.add(t)
    return out


def graph(package: str, root: Path = ROOT) -> dict[str, set[str]]:
    mods = modules(package, root)
    known = set(mods)
    return {name: imports(name, path, known) for name, path in mods.items()}


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted: every cycle."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(g.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return sorted(out)


def test_the_walker_finds_a_type_only_cycle_and_a_relative_one(tmp_path):
    pkg = tmp_path / "p" / "link"
    pkg.mkdir(parents=True)
    (tmp_path / "p" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "facade.py").write_text("from p.link.ops import Op\nfrom p.link import encode\n")
    (pkg / "ops.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from p.link.facade import Link\n"
    )
    (pkg / "encode.py").write_text("def f():\n    from .state import S\n")
    (pkg / "state.py").write_text("from . import encode\n")
    g = graph("p", tmp_path)
    assert g["p.link.facade"] == {"p.link.ops", "p.link.encode"}
    assert cycles(g) == [["p.link.encode", "p.link.state"], ["p.link.facade", "p.link.ops"]]
    (pkg / "ops.py").write_text("import math\n")
    (pkg / "state.py").write_text("import p.link\n")  # the package itself: no edge back into encode
    assert cycles(graph("p", tmp_path)) == []


@pytest.mark.parametrize("package", ["companion", "sitl"])
def test_every_package_graph_is_read(package):
    g = graph(package)
    assert f"{package}.cli" in g and g[f"{package}.cli"], "the walker read no imports"


def test_companion_link_has_no_import_cycle():
    g = graph("companion")
    link = {m: {d for d in deps if d.startswith("companion.link")} for m, deps in g.items()}
    link = {m: deps for m, deps in link.items() if m.startswith("companion.link")}
    assert "companion.link.operations" in link["companion.link.facade"]
    assert cycles(link) == [], (
        "companion/link imports itself in a circle: the parts must not import the facade"
    )
