"""The fronts reach the runner only through the run service: `cuvo run`, its many-input form, `cuvo demo`,
`cuvo report` and `cuvo.VO` neither build a `VORunner` nor import it (read from the source, AST)."""

from __future__ import annotations

import ast
from pathlib import Path

import cuvo

PACKAGE = Path(cuvo.__file__).resolve().parent
FRONTS = ("cli/run_cmd.py", "cli/run_many.py", "cli/demo_cmd.py", "cli/report_cmd.py", "api.py")
BUILDERS = {"service/run.py", "experiments/baselines.py"}
"""Where a `VORunner` is built: the service, and the experiments' method rows (runner options per row)."""


def runner_uses(source: str) -> list[int]:
    """Lines that call `VORunner(...)` or import `VORunner`."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call):
            func = node.func
            name = func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else None
            if name == "VORunner":
                lines.append(node.lineno)
        elif isinstance(node, ast.ImportFrom) and any(alias.name == "VORunner" for alias in node.names):
            lines.append(node.lineno)
    return sorted(lines)


def test_the_fronts_do_not_build_the_runner():
    found = {front: runner_uses((PACKAGE / front).read_text(encoding="utf-8")) for front in FRONTS}
    assert not any(found.values()), found


def test_only_the_service_and_the_experiment_rows_build_the_runner():
    builders = {path.relative_to(PACKAGE).as_posix() for path in PACKAGE.rglob("*.py")
                if path.name != "runner.py" and runner_uses(path.read_text(encoding="utf-8"))}
    assert builders <= BUILDERS | {"vo/__init__.py"}, builders


def test_the_check_sees_a_runner_built_in_a_function():
    source = ("def run(args):\n    from cuvo.vo.runner import VORunner\n    return VORunner(model)\n"
              "import cuvo.vo.runner as r\nr.VORunner(model)\n")
    assert runner_uses(source) == [2, 3, 5]
