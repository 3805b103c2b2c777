"""The repository's text stands on its own: no file refers to a document outside it. The one outside folder
a reader may meet is `../shared/data` / `../shared/reference` (real data and reference vectors the tests and
the example commands read)."""

from __future__ import annotations

import ast
import fnmatch
import functools
import io
import os
import re
import tokenize
from pathlib import Path

THIS_FILE = Path(__file__).resolve()  # its examples are the patterns themselves
REPO_ROOT = THIS_FILE.parents[1]
SKIPPED_DIRS = {".git", ".venv", "build", "dist", "out", "__pycache__", ".pytest_cache"}
TEXT_SUFFIXES = {".py", ".md", ".txt", ".yaml", ".yml", ".toml", ".cfg", ".ini", ".sh"}
TEXT_NAMES = {"Makefile", "run"}
"""Source, docs, configs and scripts. Recorded outputs (JSON results, images) are data, not references."""

OUTSIDE_REFERENCES = re.compile(
    r"DESIGN\s*§|DESIGN\.md"  # the design notes live in docs/design.md
    r"|/work/|/home/|/root/"  # absolute paths of a development machine
    r"|(?<![\w$])(?:\.\./)?shared/(?!data\b|reference\b)"  # ../shared holds only data and reference vectors
)


@functools.cache
def repository_text_files() -> tuple[Path, ...]:
    files = []
    for folder, dirs, names in os.walk(REPO_ROOT):
        dirs[:] = [d for d in dirs if d not in SKIPPED_DIRS and not d.endswith(".egg-info")]
        for name in names:
            path = Path(folder) / name
            if (path.suffix in TEXT_SUFFIXES or name in TEXT_NAMES) and path != THIS_FILE:
                files.append(path)
    return tuple(sorted(files))


def findings(pattern: re.Pattern, files: list[Path]) -> list[str]:
    found = []
    for path in files:
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            for match in pattern.finditer(line):
                found.append(f"{path.relative_to(REPO_ROOT)}:{number}: {match.group(0)!r} in {line.strip()[:100]}")
    return found


def test_the_scan_sees_the_code_and_the_docs():
    names = {str(p.relative_to(REPO_ROOT)) for p in repository_text_files()}
    assert {"README.md", "docs/design.md", "src/cuvo/__init__.py", "Makefile", ".ci/run", "pyproject.toml"} <= names


def test_the_pattern_catches_outside_references():
    for text in ("see DESIGN §2.1", "the DESIGN.md table", "/work/shared/paper/cuvo-paper.txt",
                 "../shared/paper/cuvo-paper.txt", "shared/DESIGN.md"):
        assert OUTSIDE_REFERENCES.search(text), text
    for text in ("docs/design.md §2.1", "../shared/data/kitti_odom_06_clip", "`shared/reference/searaft_S_ref.pt`",
                 "$SHARED/data/evo_testdata", "one shared gain"):
        assert not OUTSIDE_REFERENCES.search(text), text


def test_no_file_refers_to_a_document_outside_the_repository():
    found = findings(OUTSIDE_REFERENCES, repository_text_files())
    assert not found, "\n".join(found)


def test_design_sections_referred_to_exist():
    headings = set(re.findall(r"^#{2,3} (\d+(?:\.\d+)?)\.? ", (REPO_ROOT / "docs" / "design.md").read_text(), re.M))
    refs = re.compile(r"design\.md (§\d+(?:\.\d+)?(?:(?:,| and) §\d+(?:\.\d+)?)*)")
    missing = []
    for path in repository_text_files():
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            for match in refs.finditer(line):
                missing += [f"{path.relative_to(REPO_ROOT)}:{number}: §{s}"
                            for s in re.findall(r"§(\d+(?:\.\d+)?)", match.group(1)) if s not in headings]
    assert {"2", "2.1", "3.1", "3.2", "4", "5", "8"} <= headings
    assert not missing, "\n".join(missing)


# ------------------------------------------------------------------------------------------- a lean record
DIARY = re.compile(
    r"\bround[ -]?\d|\b(?:this|previous|next|last) release\b|\bdone[- ]when\b"  # release diaries, issue points
    r"|\bthis machine\b|\bsessions?\b|\b(?:this morning|tonight|yesterday|today)\b"  # which run, which day
    r"|\bissue #?\d+",  # the tracker is not part of the repository
    re.IGNORECASE)
"""Words of a lab notebook. Docs and docstrings say what holds now; history is in git, figures name their
machine (docs/benchmarks/README.md)."""
HISTORY_NAME = re.compile(r"round_?\d|previous|session|superseded|backup|_old\b|\bold_", re.IGNORECASE)


def prose(path: Path) -> list[tuple[int, str]]:
    """(line, text) of what a reader reads: a Markdown or YAML file whole, a Python file's docstrings (and
    other bare string statements) and comments; not its code or its messages."""
    text = path.read_text(errors="replace")
    if path.suffix != ".py":
        return list(enumerate(text.splitlines(), 1))
    found = []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
            found += [(node.lineno + i, line) for i, line in enumerate(node.value.value.splitlines())]
    for token in tokenize.generate_tokens(io.StringIO(text).readline):
        if token.type == tokenize.COMMENT:
            found.append((token.start[0], token.string))
    return found


def test_the_diary_pattern():
    for text in ("Round 5, this release", "round-3 figures", "against the Done-when point", "On this machine a",
                 "measured in this session", "the target of issue 22", "issue #3"):
        assert DIARY.search(text), text
    for text in ("the official release", "a round trip", "rounded to 6 decimals", "ground 1.4 m below",
                 "InferenceSession", "--rounds 2"):
        assert not DIARY.search(text), text


def test_docs_and_docstrings_describe_what_holds_now():
    files = [p for p in repository_text_files() if p.suffix in {".md", ".yaml", ".yml", ".py"}]
    found = [f"{path.relative_to(REPO_ROOT)}:{number}: {match.group(0)!r} in {line.strip()[:100]}"
             for path in files for number, line in prose(path) for match in DIARY.finditer(line)]
    assert not found, "\n".join(found)


def test_benchmark_record_keeps_one_file_per_configuration():
    folder = REPO_ROOT / "docs" / "benchmarks"
    names = sorted(p.name for p in folder.iterdir())
    assert [n for n in names if HISTORY_NAME.search(n)] == []
    listed = (folder / "README.md").read_text()
    assert [n for n in names if n.endswith(".json") and n not in listed] == []  # each file is described


def test_no_package_module_looks_like_a_test_file():
    """pytest collects `test_*.py` and `*_test.py`; a module of the package with such a name reads as a test."""
    modules = [p.relative_to(REPO_ROOT) for p in (REPO_ROOT / "src").rglob("*.py")
               if fnmatch.fnmatch(p.name, "test_*.py") or fnmatch.fnmatch(p.name, "*_test.py")]
    assert modules == []


def test_tests_reach_shared_only_through_the_fixture():
    """`tests/conftest.py`'s `shared_dir` is the one way to `../shared`, so that every test reading it skips
    (or, under CUVO_REQUIRE_SHARED=1, fails) when it is absent."""
    allowed = {REPO_ROOT / "tests" / "conftest.py", REPO_ROOT / "tests" / "test_shared_data.py",
               REPO_ROOT / "tests" / "trajectory" / "evo_expected" / "make_expected.py"}  # a generator, run by hand
    own_path = re.compile(r"CUVO_SHARED|[\"']shared[\"']")
    found = [f"{path.relative_to(REPO_ROOT)}:{number}: {line.strip()[:100]}"
             for path in repository_text_files() if path.suffix == ".py" and path.is_relative_to(REPO_ROOT / "tests")
             and path not in allowed
             for number, line in enumerate(path.read_text().splitlines(), 1) if own_path.search(line)]
    assert not found, "\n".join(found)
