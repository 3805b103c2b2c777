"""No circles of files: no module of `cuvo` imports, directly or through others, a module that imports it.

Imports are read from the source (AST), those inside functions too (a lazy import still ties two files
together). `from package import name` counts as an import of `package.name` when that is a module, else of the
package's `__init__`; importing a submodule does not count as importing its package.
"""

from __future__ import annotations

import ast
from pathlib import Path

import cuvo

PACKAGE = Path(cuvo.__file__).resolve().parent


def module_files(root: Path = PACKAGE) -> dict[str, Path]:
    """{dotted module name: file} of every module under `root` (named as the package `cuvo`)."""
    files = {}
    for path in sorted(root.rglob("*.py")):
        parts = ("cuvo",) + path.relative_to(root).with_suffix("").parts
        files[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return files


def import_graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """{module: the modules of `cuvo` it imports}."""
    files = module_files(root)
    graph: dict[str, set[str]] = {name: set() for name in files}
    for name, path in files.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                targets = [f"{module}.{alias.name}" if f"{module}.{alias.name}" in files else module
                           for alias in node.names]
            for target in targets:
                if target in files and target != name:
                    graph[name].add(target)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for other in sorted(graph[node]):
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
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


def test_no_import_cycles_between_files():
    assert cycles(import_graph()) == []


def test_the_search_finds_a_lazy_cycle(tmp_path):
    (tmp_path / "a.py").write_text("from cuvo.b import f\n")
    (tmp_path / "b.py").write_text("def f():\n    from cuvo import a\n")
    (tmp_path / "c.py").write_text("import cuvo.a\n")
    assert cycles(import_graph(tmp_path)) == [["cuvo.a", "cuvo.b"]]
