"""The house rules, read from the code (AST): no import circle between modules or between
packages, and pydrake imported only by the Drake-facing packages."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "iras_drake"
#: Where pydrake may be imported (packages and entry-point modules).
DRAKE_ALLOWED = ("systems", "diagram", "experiments", "commands", "cli")


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path, modules: set[str]) -> tuple[set[str], bool]:
    """Project modules ``path`` imports (anywhere in the file, functions included) and whether it
    imports pydrake."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out, drake = set(), False
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for n in names:
            if n == "pydrake" or n.startswith("pydrake."):
                drake = True
            while n and n not in modules:
                n = n.rpartition(".")[0]
            if n and n != name and n.startswith("iras_drake"):
                out.add(n)
    return out, drake


def _graph():
    files = {_module_name(p): p for p in ROOT.rglob("*.py")}
    modules = set(files)
    graph, drake = {}, {}
    for name, path in files.items():
        graph[name], drake[name] = _imports(path, modules)
    return graph, drake, files


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _package(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 else module


def test_no_circle_between_modules():
    graph, _, _ = _graph()
    # a package's __init__ importing its own modules is not a circle of the house
    g = {m: {d for d in deps if not (m.startswith(d + ".") and True)} for m, deps in graph.items()}
    assert _cycles(g) == []


def test_no_circle_between_packages():
    graph, _, _ = _graph()
    pk: dict[str, set[str]] = {}
    for m, deps in graph.items():
        pk.setdefault(_package(m), set()).update(_package(d) for d in deps if _package(d) != _package(m))
    assert _cycles(pk) == []


def test_pydrake_only_in_the_drake_facing_packages():
    _, drake, files = _graph()
    bad = sorted(m for m, uses in drake.items() if uses and m.split(".")[1:2] and
                 m.split(".")[1] not in DRAKE_ALLOWED)
    assert bad == []


def test_the_graph_reader_sees_real_imports():
    graph, drake, _ = _graph()  # the test itself can fail: it finds what is there
    assert "iras_drake.diagram.station" in graph["iras_drake.diagram.build"]
    assert drake["iras_drake.diagram.build"] and not drake["iras_drake.learning.gmr"]
    assert _cycles({"a": {"b"}, "b": {"a"}, "c": set()}) == [["a", "b"]]
