"""One definition of each table: the variant switches, the augmentation strategies, the Table VIII rows and the
allocator thresholds are each written once in `src/cuvo` (read from the source, AST), everything else derives.
"""

from __future__ import annotations

import ast
from pathlib import Path

import cuvo

PACKAGE = Path(cuvo.__file__).resolve().parent

VARIANT_NAMES = {"baseline", "context", "uncertainty", "full"}
STRATEGY_NAMES = {"none", "reversal", "hmirror", "vmirror", "rotation", "full"}
TABLE8_NAMES = {"none", "reversal", "hmirror", "vmirror", "rotation", "analogy", "analogy_loss"}


def _strings(nodes) -> set[str]:
    return {n.value for n in nodes if isinstance(n, ast.Constant) and isinstance(n.value, str)}


def collections_naming(names: set[str], root: Path = PACKAGE) -> list[str]:
    """`file:line` of every dict, tuple, list or set display (a `Literal[...]` too) whose string items hold all
    `names`, and of every string constant listing them all with commas. A dict of display labels (every value
    a string: `PAPER_LABELS`) is another fact and not counted."""
    found = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Dict):
                labels = all(isinstance(v, ast.Constant) and isinstance(v.value, str) for v in node.values)
                items = set() if labels else _strings(node.keys)
            elif isinstance(node, (ast.Tuple, ast.List, ast.Set)):
                items = _strings(node.elts)
            elif isinstance(node, ast.Constant) and isinstance(node.value, str) and "," in node.value:
                items = {part.strip() for part in node.value.split(",")}
            else:
                continue
            if names <= items:
                found.append(f"{path.relative_to(root).as_posix()}:{node.lineno}")
    return sorted(found, key=lambda where: (where.split(":")[0], int(where.split(":")[1])))


def test_variant_switches_are_one_table():
    found = collections_naming(VARIANT_NAMES)
    assert len(found) == 1 and found[0].startswith("models/pose/config.py:"), found
    inverse = [f"{p.relative_to(PACKAGE)}:{n.lineno}" for p in PACKAGE.rglob("*.py")
               for n in ast.walk(ast.parse(p.read_text(encoding="utf-8"))) if isinstance(n, ast.Dict)
               and n.keys and all(isinstance(k, ast.Tuple) and all(isinstance(e, ast.Constant) and
                                                                   isinstance(e.value, bool) for e in k.elts)
                                  for k in n.keys)]
    assert inverse == []  # (use_context, use_uncertainty) -> name is `variant_of`, read from the same table


def test_augmentation_strategies_are_one_table():
    found = collections_naming(STRATEGY_NAMES)
    assert len(found) == 1 and found[0].startswith("augment/strategies.py:"), found


def test_table8_rows_are_one_table():
    found = collections_naming(TABLE8_NAMES)  # ROWS (the overrides) and TABLE8_ROWS (their selection, in order)
    assert [f.split(":")[0] for f in found] == ["experiments/stage1_augmentation.py"] * 2, found
    # the configs/table8 presets are generated from them: tests/presets checks `table_presets --check`


def test_one_allocator_tuner():
    calls = [f"{p.relative_to(PACKAGE).as_posix()}" for p in PACKAGE.rglob("*.py")
             for n in ast.walk(ast.parse(p.read_text(encoding="utf-8")))
             if isinstance(n, ast.Attribute) and n.attr == "mallopt"]
    assert calls and set(calls) == {"allocator.py"}, calls


def test_the_search_finds_a_second_table(tmp_path):
    (tmp_path / "a.py").write_text('T = {"baseline": 1, "context": 2, "uncertainty": 3, "full": 4}\n'
                                   'LABELS = {"baseline": "B", "context": "+C", "uncertainty": "+U", "full": "F"}\n')
    (tmp_path / "b.py").write_text('from typing import Literal\nX: Literal["baseline", "context", "uncertainty", '
                                   '"full"]\nY = "baseline, context,uncertainty,full"\n')
    assert collections_naming(VARIANT_NAMES, tmp_path) == ["a.py:1", "b.py:2", "b.py:3"]


# -- the run's rules: network size, pose pairing, K^c -----------------------------------------------------


def _sites(check, root: Path = PACKAGE) -> list[str]:
    """`file:line` of every AST node of `root`'s modules for which `check(node)` holds."""
    return sorted(f"{path.relative_to(root).as_posix()}:{node.lineno}" for path in root.rglob("*.py")
                  for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))) if check(node))


def falls_back_to_image_size(node) -> bool:
    """`... or X.image_size`: a network size chosen with the config's size as the fallback."""
    return isinstance(node, ast.BoolOp) and isinstance(node.op, ast.Or) and any(
        isinstance(v, ast.Attribute) and v.attr == "image_size" for v in node.values)


def chooses_a_pairing(node) -> bool:
    """`"index" if ... else "time"`, or timestamps compared with `arange` (frame numbers taken for no time)."""
    if isinstance(node, ast.IfExp):
        return {c.value for c in (node.body, node.orelse) if isinstance(c, ast.Constant)} == {"index", "time"}
    if isinstance(node, ast.Compare):
        return any(isinstance(side, ast.Call) and getattr(side.func, "attr", getattr(side.func, "id", None)) == "arange"
                   for side in (node.left, *node.comparators))
    return False


def builds_intrinsics_layer(node) -> bool:
    """An assignment to `k_x`/`k_y`/`kx`/`ky`: the two channels of K^c computed in place."""
    return isinstance(node, ast.Assign) and any(isinstance(n, ast.Name) and n.id in {"k_x", "k_y", "kx", "ky"}
                                                for target in node.targets for n in ast.walk(target))


def test_one_network_size_rule():
    """`cuvo.models.provenance.network_size(model)`: the weights' size, else `config.image_size`. A training run's
    checkpoint records its `image_size` as the weights' size (`weights/checkpoint.py`, what the record holds)."""
    assert [s.split(":")[0] for s in _sites(falls_back_to_image_size)] == ["models/provenance.py",
                                                                         "weights/checkpoint.py"]


def test_one_pose_pairing_rule():
    """`cuvo.trajectory.associate.pose_pairing`, for `cuvo eval`, `cuvo report` and the plots."""
    assert [s.split(":")[0] for s in _sites(chooses_a_pairing)] == ["trajectory/associate.py"]


def test_one_intrinsics_layer_builder():
    """`cuvo.models.pose.inputs.transformed_intrinsics_layer`; its numbers against the step-by-step construction
    are in tests/models/pose/test_pose_inputs.py."""
    assert {s.split(":")[0] for s in _sites(builds_intrinsics_layer)} == {"models/pose/inputs.py"}


def test_the_rule_searches_find_the_copies(tmp_path):
    (tmp_path / "a.py").write_text('size = info.get("network_size") or model.config.image_size\n'
                                   'match = "index" if both else "time"\n'
                                   'same = bool(np.all(t == np.arange(len(t))))\n'
                                   'k_x = ((u - cx + 0.5) / fx)\n')
    assert _sites(falls_back_to_image_size, tmp_path) == ["a.py:1"]
    assert _sites(chooses_a_pairing, tmp_path) == ["a.py:2", "a.py:3"]
    assert _sites(builds_intrinsics_layer, tmp_path) == ["a.py:4"]
