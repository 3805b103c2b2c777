"""Layers only point down: no module imports a top-level package of `cuvo` from a higher (or its own) layer;
and no two files import each other, directly or through others.

The order lives in `cuvo._layers.LAYERS`. Imports are read from the source (AST), including the ones inside
functions and `TYPE_CHECKING` blocks, so a lazy import cannot hide an upward dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import cuvo
from cuvo._layers import LAYERS, ROOT_NAMES

PACKAGE = Path(cuvo.__file__).resolve().parent


def layer_of() -> dict[str, int]:
    return {name: index for index, names in enumerate(LAYERS) for name in names}


def module_name(path: Path, root: Path) -> str:
    parts = ("cuvo",) + path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path, root: Path) -> list[tuple[int, str, tuple[str, ...]]]:
    """(line, absolute module name, imported names) of every import statement in the file."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name, ()) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.append((node.lineno, module, tuple(alias.name for alias in node.names)))
    return found


def top_level(path: Path, root: Path) -> str:
    rel = path.relative_to(root)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def upward_imports(root: Path = PACKAGE) -> list[str]:
    layers = layer_of()
    problems = []
    for path in sorted(root.rglob("*.py")):
        if path == root / "__init__.py":
            continue  # the root re-exports the public API (lazily) from the top
        own = top_level(path, root)
        for line, module, names in imported_modules(path, root):
            parts = module.split(".")
            if parts[0] != "cuvo":
                continue
            where = f"{path.relative_to(root.parent)}:{line}"
            if len(parts) == 1:
                extra = sorted(set(names) - set(ROOT_NAMES))
                if extra:
                    problems.append(f"{where}: imports {extra} from the root package; import the defining module")
                continue
            target = parts[1]
            if target == own:
                continue
            if target not in layers:
                problems.append(f"{where}: cuvo.{target} is in no layer of cuvo._layers.LAYERS")
            elif layers[target] >= layers[own]:
                problems.append(f"{where}: cuvo.{own} (layer {layers[own]}) imports cuvo.{target} "
                                f"(layer {layers[target]})")
    return problems


def test_every_top_level_package_has_a_layer():
    names = {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir()
             if (p.suffix == ".py" and p.name != "__init__.py") or (p / "__init__.py").is_file()}
    listed = [n for layer in LAYERS for n in layer]
    assert len(listed) == len(set(listed)), "a package is listed twice in LAYERS"
    assert sorted(names - set(listed)) == [], "top-level packages missing from cuvo._layers.LAYERS"
    assert sorted(set(listed) - names) == [], "LAYERS names packages that do not exist"


def test_imports_only_point_down():
    assert upward_imports() == []


def test_the_check_sees_upward_and_lazy_imports(tmp_path):
    """The checker itself: an upward import inside a function, a relative one and a root import are found."""
    root = tmp_path / "cuvo"
    (root / "models").mkdir(parents=True)
    (root / "train").mkdir()
    for package in (root, root / "models", root / "train"):
        (package / "__init__.py").write_text("")
    (root / "models" / "net.py").write_text("def f():\n    from cuvo.train.config import X\n")
    (root / "models" / "rel.py").write_text("from ..train import config\nfrom . import net\n")
    (root / "models" / "root.py").write_text("from cuvo import __version__, VO\n")
    (root / "train" / "ok.py").write_text("import cuvo.models.net\nfrom cuvo.errors import UserError\n")
    models, train = layer_of()["models"], layer_of()["train"]
    assert upward_imports(root) == [
        f"cuvo/models/net.py:2: cuvo.models (layer {models}) imports cuvo.train (layer {train})",
        f"cuvo/models/rel.py:1: cuvo.models (layer {models}) imports cuvo.train (layer {train})",
        "cuvo/models/root.py:1: imports ['VO'] from the root package; import the defining module",
    ]


def test_the_design_notes_list_the_layers_as_declared():
    """docs/design.md §10.1 names every layer's packages in the order of `LAYERS`."""
    import re

    text = (PACKAGE.parents[1] / "docs" / "design.md").read_text(encoding="utf-8")
    section = text.split("### 10.1 Layers", 1)[1].split("### 10.2", 1)[0]
    rows = re.findall(r"^\| (\d+) \| ([^|]+) \|", section, re.M)
    listed = [tuple(re.findall(r"`([\w_]+)`", packages)) for _, packages in rows]
    assert [int(n) for n, _ in rows] == list(range(len(LAYERS)))
    assert [tuple(sorted(names)) for names in listed] == [tuple(sorted(names)) for names in LAYERS]


# -- no circles of files ------------------------------------------------------------------------------
# `from package import name` counts as an import of `package.name` when that is a module, else of the package's
# `__init__`; importing a submodule does not count as importing its package. Lazy imports count: they tie two
# files together as much as the others.


def import_graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """{module: the modules of `cuvo` it imports}, from the source (AST; imports inside functions too)."""
    files = {module_name(path, root): path for path in sorted(root.rglob("*.py"))}
    graph: dict[str, set[str]] = {name: set() for name in files}
    for name, path in files.items():
        for _, module, names in imported_modules(path, root):
            targets = [f"{module}.{n}" if f"{module}.{n}" in files else module for n in names] or [module]
            graph[name] |= {target for target in targets if target in files and target != name}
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
    """No module imports, directly or through others, a module that imports it."""
    assert cycles(import_graph()) == []


def test_the_search_finds_a_lazy_cycle(tmp_path):
    (tmp_path / "__init__.py").write_text("")
    (tmp_path / "a.py").write_text("from cuvo.b import f\n")
    (tmp_path / "b.py").write_text("def f():\n    from cuvo import a\n")
    (tmp_path / "c.py").write_text("import cuvo.a\n")
    assert cycles(import_graph(tmp_path)) == [["cuvo.a", "cuvo.b"]]
