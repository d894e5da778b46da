"""The package's architecture: the import-linter contracts of .importlinter (layers, independent
siblings, who may use the flight link and the heavy estimators) are kept, and no two modules
import each other through any chain. grimp, like import-linter, counts imports inside functions."""

import subprocess
import sys
from pathlib import Path

import grimp

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "vioquad_drake"
_LINT = "import sys; from importlinter.cli import lint_imports_command; lint_imports_command()"


def module_cycles(graph) -> list:
    """One import cycle, as a closed path [a, b, ..., a], per strongly connected set of modules,
    with the size of that set. A package's imports of its own submodules (re-exports in an `__init__`) are left
    out: Python imports a package before its submodules, so those are never a real cycle."""
    modules = sorted(graph.modules)
    edges = {m: sorted(d for d in graph.find_modules_directly_imported_by(m)
                       if d in graph.modules and not d.startswith(m + "."))
             for m in modules}
    index, low, stack, on_stack, components = {}, {}, [], set(), []

    def connect(v):     # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                components.append(set(component))

    for m in modules:
        if m not in index:
            connect(m)
    return [(_closed_path(edges, sorted(c)[0], c), len(c)) for c in components]


def _closed_path(edges, start, component) -> list:
    """The shortest path start -> ... -> start inside one strongly connected component."""
    parent, frontier = {}, [start]
    while frontier:
        following = []
        for v in frontier:
            for w in edges[v]:
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(parent[path[-1]])
                    return path[::-1] + [start]
                if w in component and w not in parent:
                    parent[w] = v
                    following.append(w)
        frontier = following
    raise AssertionError(f"{start} is on no cycle of {sorted(component)}")


def test_import_contracts_are_kept():
    result = subprocess.run([sys.executable, "-c", _LINT, ".importlinter", "--no-cache",
                             "--no-logo"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f"lint-imports .importlinter:\n{result.stdout}{result.stderr}"


def test_no_import_cycles_between_modules():
    cycles = module_cycles(grimp.build_graph(PACKAGE, cache_dir=None))
    assert not cycles, "import cycles (imports inside functions count):\n" + "\n".join(
        f"{' -> '.join(path)}  ({size} modules reach each other)" for path, size in cycles)


def test_the_cycle_search_finds_a_cycle_through_a_chain_and_skips_package_reexports():
    graph = grimp.ImportGraph()
    for importer, imported in [("p.a", "p.b"), ("p.b", "p.c"), ("p.c", "p.a"), ("p.c", "p.d"),
                               ("p", "p.a"), ("p.a", "p"), ("p.d", "p.e")]:
        graph.add_import(importer=importer, imported=imported)
    assert module_cycles(graph) == [(["p.a", "p.b", "p.c", "p.a"], 3)]
