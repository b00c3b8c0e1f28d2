"""The emulator's layers depend one way: no import cycle among the modules of ``sitl`` (issue 18 item 6).

Every import counts, also the ones under ``if TYPE_CHECKING`` and inside functions: a cycle there is still
two modules that each need the other. ``from PKG import NAME`` depends on the submodule ``PKG.NAME`` when
there is one, else on the package; a package's ``__init__`` (which only re-exports) is not a node.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _modules(package: str) -> dict[str, Path]:
    base = ROOT / package.replace(".", "/")
    out = {}
    for path in base.rglob("*.py"):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        out[".".join(parts)] = path
    return out


def import_graph(package: str) -> dict[str, set[str]]:
    """module -> the modules of ``package`` it imports (package ``__init__`` files left out as nodes)."""
    mods = _modules(package)
    packages = {m for m, p in mods.items() if p.name == "__init__.py"}
    graph: dict[str, set[str]] = {}
    for mod, path in mods.items():
        if mod in packages:
            continue
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                deps.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for a in node.names:
                    sub = f"{node.module}.{a.name}"
                    deps.add(sub if sub in mods else node.module)
        graph[mod] = {d for d in deps if d in mods and d not in packages and d != mod}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle (its modules in order, the first repeated at the end), or None."""
    state: dict[str, int] = {}  # 1 on the path, 2 done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                return path[path.index(d) :] + [d]
            if d not in state and (c := visit(d)):
                return c
        path.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (c := visit(m)):
            return c
    return None


def test_find_cycle_finds_a_two_module_cycle():
    # the checker itself (it is what fails on the old rules <-> core pair)
    assert find_cycle({"a": {"b"}, "b": {"a"}}) == ["a", "b", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_autopilot_rules_do_not_import_the_state_machine():
    g = import_graph("sitl")
    # core asks the rules; the rules (and the flavors built on them) never import core
    assert "sitl.autopilot.rules" in g["sitl.autopilot.core"]
    for mod in ("rules", "ardupilot", "px4", "flavors"):
        assert "sitl.autopilot.core" not in g[f"sitl.autopilot.{mod}"], mod


def test_sitl_has_no_import_cycle():
    assert find_cycle(import_graph("sitl")) is None
