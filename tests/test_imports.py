"""The package's import graph has no circle (module-level and function-local imports alike; imports only
for type checkers or under ``if __name__ == "__main__"`` do not count)."""

from __future__ import annotations

import ast
from pathlib import Path

import gstereo

ROOT = Path(gstereo.__file__).parent


def _graph() -> dict:
    mods = {}
    for f in ROOT.rglob("*.py"):
        parts = f.relative_to(ROOT.parent).with_suffix("").parts
        mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    graph = {m: set() for m in mods}
    for m, f in mods.items():
        pkg = m if f.name == "__init__.py" else m.rsplit(".", 1)[0]
        tree = ast.parse(f.read_text())
        skip = {id(x) for n in ast.walk(tree) if isinstance(n, ast.If)
                and any(s in ast.unparse(n.test) for s in ("TYPE_CHECKING", "__main__")) for x in ast.walk(n)}
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.ImportFrom):
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1] if node.level else []
                target = ".".join(base + ([node.module] if node.module else []))
                for a in node.names:
                    graph[m] |= {f"{target}.{a.name}"} & mods.keys() or {target} & mods.keys()
            elif isinstance(node, ast.Import):
                graph[m] |= {a.name for a in node.names} & mods.keys()
    return graph


def _cycle(graph: dict) -> list:
    """One import circle as a list of modules (empty when there is none): depth-first search."""
    state, path = {}, []

    def visit(v):
        state[v] = 1
        path.append(v)
        for w in sorted(graph[v]):
            if state.get(w) == 1 and w != v:
                return path[path.index(w):] + [w]
            if w not in state:
                found = visit(w)
                if found:
                    return found
        state[v] = 2
        path.pop()
        return []

    for v in sorted(graph):
        if v not in state:
            found = visit(v)
            if found:
                return found
    return []


def test_the_package_has_no_import_circle():
    graph = _graph()
    assert len(graph) > 50 and graph["gstereo.cli"]  # the graph is read, not empty
    assert _cycle(graph) == [], " -> ".join(_cycle(graph))


def test_the_circle_finder_finds_one():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
