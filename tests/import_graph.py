"""The repository's import graph, read from the source (no module is imported): for the layering
test and for anyone who wants to see what depends on what (``python -m tests.import_graph``)."""

import ast
import functools
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NAMESPACE = "lfp_baxter"
LAYERS = {"core", "lfp", "drivers", "calibration", "robots"}  # the folders, each lfp_baxter.FOLDER


@functools.cache
def modules() -> dict[str, Path]:
    """Every module of the five folders by dotted name (found on disk: new modules are covered too)."""
    found = {}
    for folder in sorted(LAYERS):
        for path in sorted((ROOT / folder).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join([NAMESPACE, *parts])] = path
    return found


@functools.cache
def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(), str(path))


def imports_of(path: Path, lazy_too: bool = True, names: bool = False):
    """The modules ``path`` imports (absolute imports; inside functions too unless not ``lazy_too``;
    guarded top-level imports, under ``if`` or ``try``, always). ``from P import m`` where ``P.m``
    is one of our modules names ``P.m``. With ``names``: (module, imported names) pairs instead."""
    tree = _tree(path)
    nodes = ast.walk(tree) if lazy_too else _top_level(tree.body)
    found = []
    for node in nodes:
        if isinstance(node, ast.Import):
            found.extend((alias.name, ()) for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            plain = []
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                if sub in modules():
                    found.append((sub, ()))
                else:
                    plain.append(alias.name)
            if plain or not node.names:
                found.append((node.module, tuple(plain)))
    return found if names else {module for module, _ in found}


def _top_level(body):
    for node in body:
        yield node
        if isinstance(node, (ast.If, ast.Try)):  # guarded imports still load
            for field in ("body", "orelse", "finalbody"):
                yield from _top_level(getattr(node, field, []))
            for handler in getattr(node, "handlers", []):
                yield from _top_level(handler.body)


def import_graph() -> dict[str, set[str]]:
    """Module -> the modules of ours it imports."""
    ours = modules()
    return {name: {m for m in imports_of(path) if m in ours and m != name} for name, path in ours.items()}


def package_of(module: str) -> str:
    """A package is its own package; a module's is the folder it lies in."""
    return module if modules()[module].name == "__init__.py" else module.rsplit(".", 1)[0]


def package_graph() -> dict[str, set[str]]:
    """Package -> the packages it imports from, a package's own sub-packages and parents aside
    (a package's ``__init__`` gathering its modules is no dependency between packages)."""
    graph: dict[str, set[str]] = {}
    for module, imported in import_graph().items():
        mine = package_of(module)
        graph.setdefault(mine, set())
        for other in map(package_of, imported):
            if other != mine and not other.startswith(mine + ".") and not mine.startswith(other + "."):
                graph[mine].add(other)
    return graph


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """The cycles of a graph: its strongly connected components of more than one node, each sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []
    counter = iter(range(sys.maxsize))

    def visit(node):
        index[node] = low[node] = next(counter)
        stack.append(node)
        on_stack.add(node)
        for other in graph.get(node, ()):
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while True:
                other = stack.pop()
                on_stack.discard(other)
                component.append(other)
                if other == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return sorted(found)


if __name__ == "__main__":
    for package, imported in sorted(package_graph().items()):
        print(package.removeprefix(NAMESPACE + "."), "->", ", ".join(sorted(p.removeprefix(NAMESPACE + ".") for p in imported)))
    print("module cycles:", strongly_connected(import_graph()))
    print("package cycles:", strongly_connected(package_graph()))
