"""The package's import graph (issue 37 item 3): no module imports one that imports it back, at module
level or inside a function (a deferred import hides a circle, it does not remove it), and the module-
level graph has no longer circles either."""

import ast
import sys
from pathlib import Path

import dualexpo

ROOT = Path(dualexpo.__file__).parent


def _modules():
    mods = {}
    for p in ROOT.rglob("*.py"):
        parts = p.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        mods[name] = p
    return mods


def _graph(module_level_only: bool):
    mods = _modules()
    known = set(mods) | {"dualexpo._native"}  # the extension module imports nothing of the package

    def owner(target):
        while target and target not in known:
            target = target.rpartition(".")[0]
        return target

    graph = {}
    for m, p in mods.items():
        tree = ast.parse(p.read_text())
        nodes = tree.body if module_level_only else ast.walk(tree)
        pkg = m if p.name == "__init__.py" else m.rpartition(".")[0]
        deps = set()
        for n in nodes:
            if isinstance(n, ast.ImportFrom):
                if n.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - (n.level - 1)]
                    target = ".".join(base + ([n.module] if n.module else []))
                else:
                    target = n.module or ""
                # ``from X import y``: the module X.y where y is one, else X (or the module holding it).
                deps |= {owner(f"{target}.{a.name}") for a in n.names}
            elif isinstance(n, ast.Import):
                deps |= {owner(a.name) for a in n.names}
        graph[m] = {d for d in deps if d and d != m and d.startswith("dualexpo") and d != "dualexpo._native"}
    return graph


def _is_reexport(a, b):
    """A package's __init__ re-exporting its own submodules, and those importing a sibling through it
    (``from . import x``), is the package's face, not a circle between two modules."""
    return b.startswith(a + ".") or a.startswith(b + ".")


def test_no_module_imports_one_that_imports_it_back():
    g = _graph(module_level_only=False)
    pairs = sorted({tuple(sorted((a, b))) for a in g for b in g[a] if a in g.get(b, ()) and not _is_reexport(a, b)})
    assert pairs == [], f"modules that import each other: {pairs}"


def test_the_module_level_graph_has_no_circles():
    g = _graph(module_level_only=True)
    index, low, stack, on, circles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g[v]:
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
                circles.append(sorted(comp))

    for v in g:
        if v not in index:
            visit(v)
    assert circles == [], f"module-level import circles: {circles}"


def test_the_graph_sees_a_circle_when_there_is_one(tmp_path, monkeypatch):
    """The check itself: two modules importing each other inside functions are found."""
    pkg = tmp_path / "dualexpo"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "a.py").write_text("def f():\n    from .b import g\n")
    (pkg / "sub" / "b.py").write_text("def g():\n    from . import a\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", pkg)
    g = _graph(module_level_only=False)
    assert "dualexpo.sub.b" in g["dualexpo.sub.a"] and "dualexpo.sub.a" in g["dualexpo.sub.b"]
