"""The README stays a five-minute read, and the docs point only at what the repository holds.

README.md: at most 300 lines, the first results table before line 60, at most 5 commit hashes,
no issue numbers. README.md, every ``docs/**/*.md`` and CHANGELOG.md (when present): every
relative Markdown link and every backticked repository path exists. Every lab-record entry
``docs/experiments/2*.md`` names its date, a commit and a command.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
EXPERIMENTS = ROOT / "docs" / "experiments"

MAX_LINES = 300
FIRST_TABLE_BEFORE = 60
MAX_HASHES = 5

PATH_PREFIXES = ("docs/", "data/", "stages/", "tests/", "vtgrasp_cli/")
TOP_LEVEL_FILES = ("Makefile", "pyproject.toml")
EXTENSIONS = (
    ".md", ".py", ".toml", ".yaml", ".yml", ".json", ".csv", ".png", ".urdf", ".pt", ".h5",
    ".obj", ".ply", ".npy", ".txt",
)  # fmt: skip
PENDING: tuple[str, ...] = ()
"""Paths a change in progress promises, accepted while missing (none now); drop one once it
lands."""

HASH = re.compile(r"\b[0-9a-f]{7,40}\b")
ISSUE = re.compile(r"\bissues?[ -]?#?\d+|(?<![\w&/])#\d+\b", re.IGNORECASE)
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
CODE_SPAN = re.compile(r"`([^`\n]+)`")
FENCE = re.compile(r"^\s*(```|~~~)")


def _docs() -> list[Path]:
    files = [README, *sorted((ROOT / "docs").rglob("*.md"))]
    changelog = ROOT / "CHANGELOG.md"
    return files + ([changelog] if changelog.is_file() else [])


def _split(text: str) -> tuple[list[str], list[str]]:
    """(prose lines, lines inside fenced code blocks), fences themselves dropped."""
    prose, code, fenced = [], [], False
    for line in text.splitlines():
        if FENCE.match(line):
            fenced = not fenced
            continue
        (code if fenced else prose).append(line)
    return prose, code


def _is_hash(word: str) -> bool:
    return any(c.isdigit() for c in word) and any(c.isalpha() for c in word)


def _repo_path(token: str) -> str | None:
    """The repository path a token names, or None when it does not look like one."""
    token = token.strip("[](),;:'\"").split("::")[0].rstrip(".")
    if not token or any(c in token for c in "<>{}$=\\") or "..." in token:
        return None
    if token.startswith(("/", "~", "http:", "https:")):
        return None  # absolute paths and addresses are not the repository's
    if "/" not in token:
        top = token in TOP_LEVEL_FILES or re.fullmatch(r"[A-Z][A-Z_-]*\.md", token)
        return token if top else None
    if token.startswith(PATH_PREFIXES) and ("/" in token or token.endswith(EXTENSIONS)):
        return token
    return None


def _exists(path: str) -> bool:
    if path.startswith(PENDING) or path in PENDING:
        return True
    if "*" in path:
        return any(ROOT.glob(path))
    return (ROOT / path).exists()


def _missing_paths(doc: Path) -> list[str]:
    text = doc.read_text(encoding="utf-8")
    prose, code = _split(text)
    missing = []
    for target in LINK.findall("\n".join(prose)):
        if target.startswith(("http:", "https:", "mailto:", "#")):
            continue
        rel = target.split("#")[0]
        if rel.startswith("/"):
            continue
        resolved = (doc.parent / rel).resolve()
        try:
            inside = resolved.relative_to(ROOT).as_posix()
        except ValueError:
            missing.append(f"link {target} (outside the repository)")
            continue
        if not _exists(inside):
            missing.append(f"link {target}")
    tokens = [t for span in CODE_SPAN.findall("\n".join(prose)) for t in span.split()]
    tokens += [t for line in code for t in line.split()]
    for token in tokens:
        path = _repo_path(token)
        if path is not None and not _exists(path):
            missing.append(f"path {path}")
    return missing


def test_readme_is_short() -> None:
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= MAX_LINES, f"README.md has {len(lines)} lines (at most {MAX_LINES})"


def test_readme_results_table_comes_early() -> None:
    lines = README.read_text(encoding="utf-8").splitlines()
    fenced = False
    for number, (line, following) in enumerate(zip(lines, lines[1:] + [""], strict=True), start=1):
        if FENCE.match(line):
            fenced = not fenced
        elif not fenced and line.startswith("|") and re.match(r"^\|\s*:?-{3,}", following):
            assert number < FIRST_TABLE_BEFORE, f"the first table starts at line {number}"
            return
    pytest.fail("README.md has no Markdown table")


def test_readme_names_few_commits() -> None:
    hashes = {w for w in HASH.findall(README.read_text(encoding="utf-8")) if _is_hash(w)}
    assert len(hashes) <= MAX_HASHES, f"{len(hashes)} commit hashes: {sorted(hashes)}"


def test_readme_names_no_issues() -> None:
    found = ISSUE.findall(README.read_text(encoding="utf-8"))
    assert not found, f"issue numbers in README.md: {found}"


@pytest.mark.parametrize("doc", _docs(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_links_and_paths_exist(doc: Path) -> None:
    missing = _missing_paths(doc)
    assert not missing, f"{doc.relative_to(ROOT)} names what the repository lacks: {missing}"


ENTRIES = sorted(EXPERIMENTS.glob("2*.md"))


def test_there_are_entries() -> None:
    assert ENTRIES, "docs/experiments holds no dated entry"


@pytest.mark.parametrize("entry", ENTRIES, ids=lambda p: p.name)
def test_experiment_entry_has_date_commit_command(entry: Path) -> None:
    text = entry.read_text(encoding="utf-8")
    date = re.match(r"\d{4}-\d{2}-\d{2}", entry.name)
    assert date, f"{entry.name}: name it YYYY-MM-DD-<topic>.md"
    assert date.group(0) in text.splitlines()[0], f"{entry.name}: the title names another date"
    commits = [w for w in re.findall(r"`([0-9a-f]{7,40})`", text) if _is_hash(w)]
    assert commits, f"{entry.name}: names no commit"
    assert re.search(r"(^|[\s`])(vtgrasp |make |pytest)", text, re.MULTILINE), (
        f"{entry.name}: names no vtgrasp, make or pytest command"
    )
