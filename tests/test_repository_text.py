"""The repository's text stands on its own: no file refers to a document outside it. The one outside folder
a reader may meet is `../shared/data` / `../shared/reference` (real data and reference vectors the tests and
the example commands read)."""

from __future__ import annotations

import re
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


def repository_text_files() -> list[Path]:
    files = []
    for path in REPO_ROOT.rglob("*"):
        relative = path.relative_to(REPO_ROOT)
        if any(part in SKIPPED_DIRS or part.endswith(".egg-info") for part in relative.parts[:-1]):
            continue
        if path.is_file() and (path.suffix in TEXT_SUFFIXES or path.name in TEXT_NAMES) and path != THIS_FILE:
            files.append(path)
    return files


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
