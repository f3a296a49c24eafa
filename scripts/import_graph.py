"""The project's import graph, module -> module, with its cycles.

    .venv/bin/python scripts/import_graph.py [--cycles-only]

Reads the source with ``ast`` (nothing is imported), so it works without a Mitsuba variant. Every
import counts, including those inside functions: a cycle through a deferred import is still a
cycle in the design. Prints one ``a -> b`` line per edge, then ``cycle: a -> b -> a`` per cycle.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("whitted_plugin", "validation", "blender_addon")
# Installed names of folders that install under another name (setup.py): the graph uses the folder's.
ALIASES = {"whitted_plugin.validation": "validation"}


def canonical(dotted: str) -> str:
    """``whitted_plugin.validation.cases`` -> ``validation.cases``; other names unchanged."""
    for installed, folder in ALIASES.items():
        if dotted == installed or dotted.startswith(installed + "."):
            return folder + dotted[len(installed):]
    return dotted


def modules(root: Path = ROOT) -> dict[str, Path]:
    """Module name -> file for every module of the project's packages."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _resolve(name: str, level: int, current: str, is_package: bool) -> str:
    if level == 0:
        return name
    base = current.split(".")
    base = base if is_package else base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join([*base, name] if name else base)


def edges(root: Path = ROOT) -> dict[str, set[str]]:
    """Module -> the project modules it imports (the longest project module a dotted name names)."""
    mods = modules(root)
    graph: dict[str, set[str]] = {m: set() for m in mods}

    def target(dotted: str) -> str | None:
        parts = canonical(dotted).split(".")
        for k in range(len(parts), 0, -1):
            cand = ".".join(parts[:k])
            if cand in mods:
                return cand
        return None

    for mod, path in mods.items():
        is_package = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(node.module or "", node.level, mod, is_package)
                names = [f"{base}.{a.name}" for a in node.names]
            for n in names:
                t = target(n)
                if t is not None and t != mod:
                    graph[mod].add(t)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]
    sys.setrecursionlimit(10000)

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles-only", action="store_true")
    args = ap.parse_args(argv)
    graph = edges()
    if not args.cycles_only:
        for a in sorted(graph):
            for b in sorted(graph[a]):
                print(f"{a} -> {b}")
    found = cycles(graph)
    for comp in found:
        print("cycle: " + ", ".join(comp))
    print(f"{sum(map(len, graph.values()))} edges, {len(found)} cycles")
    return 0


if __name__ == "__main__":
    sys.exit(main())
