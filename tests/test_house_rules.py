"""House rules for the code under ``stages/`` (issue 31, part 4: code that explains the code).

Every module is read as text and with ``ast`` (not imported).

(a) **No lab record in the code.** Docstrings (every string statement: module, class, function
    and attribute docstrings) and ``#`` comments say what the code does and why, with sources
    for physical values; dated results belong in ``docs/`` and the README. A docstring or
    comment may not contain

    - a date: ISO (``2026-12-24``) or a month and day (``Dec 24``, ``24 December``);
    - a commit hash: a word of 7 to 40 hex digits with at least one digit and one letter
      (string constants in code, such as a file's sha256, are not docstrings and are not read);
    - a count of outcomes: ``N/M`` or ``N of M`` (whole numbers; not a chain ``a / b / c``,
      not a fraction with a unit such as ``1/300 s``) within four words of scenes, plans,
      paths, searches, episodes, grasps, trials, approaches, closings, yaws, times, lifts, a
      survey or an evaluation (a sentence quoting the paper's own counts is exempt: it is a
      source); ``lifted N``; ``N/M against N/M``; ``N/M -> N/M``;
    - "until", "since" or "as of" a date or commit.

    A path under ``docs/`` (``docs/experiments/2026-12-25-execution.md``) is a pointer to the
    record, not a record, and is removed before the checks.

(b) **Short functions.** No function or method is longer than :data:`MAX_LINES` lines
    (``end_lineno - lineno + 1``, decorators not counted) unless :data:`LONG_FUNCTIONS` names
    it, keyed ``"path:qualname"``, with the reason.
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MODULES = sorted((REPO / "stages").rglob("*.py"))

MAX_LINES = 80
LONG_FUNCTIONS: dict[str, str] = {}
"""Functions allowed over :data:`MAX_LINES`, ``"path:qualname"`` -> why."""

# ------------------------------------------------------------------------------ (a) the record

_MONTHS = (
    "January|February|March|April|June|July|August|September|October|November|December|"
    "Jan|Feb|Mar|Apr|Jun|Jul|Aug|Sep|Sept|Oct|Nov|Dec"
)  # "May" left out: "may 5" is a verb more often than a date
_DOCS_PATH = re.compile(r"docs/[\w./-]+")
_COUNTED = re.compile(
    r"\(?(?:scenes?|plans?|paths|searches|episodes?|grasps|trials?|approach(?:es)?|closings?"
    r"|yaws?|times|lift(?:s|ed)?|survey(?:'s)?|evaluation(?:'s)?)\b[,.;:)]*",
    re.IGNORECASE,
)
NEAR = 4
"""Words either side of a count searched for what it counts."""
RULES: dict[str, re.Pattern] = {
    "ISO date": re.compile(r"\b20\d\d-[01]\d-[0-3]\d\b"),
    "month-day date": re.compile(
        rf"\b(?:{_MONTHS})\.? [0-3]?\d(?:st|nd|rd|th)?\b|\b[0-3]?\d(?:st|nd|rd|th)? (?:{_MONTHS})\b"
    ),
    "commit hash": re.compile(
        r"(?<![\w./+-])(?=[0-9a-f]*[0-9])(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}(?![\w/+-])"
    ),
    "lifted N": re.compile(r"\blifted (?:only |just )?\d+\b"),
    "N/M against N/M": re.compile(r"\b\d+ ?/ ?\d+ (?:against|vs\.?|->) \d+ ?/ ?\d+\b"),
    "until a date or commit": re.compile(
        r"\b(?:[Uu]ntil|[Ss]ince|[Aa]s of) (?:20\d\d|commit|`?[0-9a-f]{7,40}\b)"
    ),
}
_UNIT = r"(?:s|ms|m|mm|cm|Hz|rad|N|kg|deg)\b"
_COUNT = re.compile(
    rf"(?<![\d.,/=])(?<!/ )(?<!= )\d+ ?/ ?\d+(?![\d.,]| ?/)(?! {_UNIT})(?!{_UNIT})"
    r"|(?<![\d.,])\d+ (?:out )?of \d+(?![\d.,])"
)
_SENTENCE_END = re.compile(r"(?<=[.;!?])\s+(?=[A-Z(`])|\n\s*\n")


def _texts(path: Path) -> list[tuple[int, str]]:
    """(first line, text) of every docstring and every block of consecutive ``#`` comments."""
    source = path.read_text()
    texts = []
    for node in ast.walk(ast.parse(source)):
        if (
            isinstance(node, ast.Expr)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
        ):
            texts.append((node.lineno, node.value.value))
    block: list[str] = []
    start = last = 0
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type != tokenize.COMMENT:
            continue
        line = token.start[0]
        if block and line != last + 1:
            texts.append((start, " ".join(block)))
            block = []
        if not block:
            start = line
        block.append(token.string.lstrip("#").strip())
        last = line
    if block:
        texts.append((start, " ".join(block)))
    return texts


def record_findings(path: Path) -> list[str]:
    """``"line: rule: excerpt"`` for each piece of lab record in ``path``'s docstrings and
    comments (line: where the docstring or comment block starts, plus the match's line in it)."""
    findings = []
    for first, raw in _texts(path):
        text = _DOCS_PATH.sub("docs/...", raw)

        def found(rule: str, start: int, excerpt: str, first=first, text=text) -> None:
            line = first + text.count("\n", 0, start)
            findings.append(f"{line}: {rule}: {excerpt!r}")

        for rule, pattern in RULES.items():
            for match in pattern.finditer(text):
                found(rule, match.start(), match.group(0))
        offset = 0
        for sentence in _SENTENCE_END.split(text):
            at = text.find(sentence, offset)
            offset = at + len(sentence)
            if "paper" in sentence:
                continue
            for match in _COUNT.finditer(sentence):
                before = sentence[: match.start()].split()[-NEAR:]
                after = sentence[match.end() :].split()[:NEAR]
                if any(_COUNTED.fullmatch(word) for word in before + after):
                    found("count of outcomes", at + match.start(), match.group(0))
    return findings


def _relative(path: Path) -> str:
    return path.relative_to(REPO).as_posix()


@pytest.mark.parametrize("path", MODULES, ids=_relative)
def test_no_dated_results_counts_or_commits_in_docstrings(path):
    findings = record_findings(path)
    assert not findings, f"{_relative(path)}: lab record in the code (belongs in docs/):\n" + (
        "\n".join(findings)
    )


@pytest.mark.parametrize(
    "text",
    [
        "Measured on 2026-12-24: better.",
        "(Until Dec 24 the differences were ...)",
        "the fix of `a582a52` against `21d3376`",
        "ours lifted 23/54 against 11/54 with N = 1.",
        "8 of 54 ycb-like survey scenes got none.",
        "gripping with the touching tips only lifted 9, with all four 16",
        "9/18 -> 0/18",
    ],
)
def test_the_record_rules_catch_a_planted_record(tmp_path, text):
    planted = tmp_path / "planted.py"
    planted.write_text(f'"""{text}"""\n\n# {text}\nx = 1\n')
    assert len(record_findings(planted)) >= 2  # the docstring and the comment


@pytest.mark.parametrize(
    "text",
    [
        "s; 1/300 s divides the 10 ms control period (1/240 s is PyBullet's default).",
        "measured: docs/experiments/2026-12-25-execution.md",
        "lift 15 cm, hold 1 s, judge",
        "the paper could not execute 72 of 150 low-profile attempts",
        "sha256 of the file, as stored",
        "every third labelled query of each view (1024 of 3072)",
    ],
)
def test_the_record_rules_pass_technical_text(tmp_path, text):
    plain = tmp_path / "plain.py"
    plain.write_text(f'"""{text}"""\n\nDIGEST = "9f86d081884c7d659a2feaa0c55ad015"\n')
    assert record_findings(plain) == []


# ------------------------------------------------------------------------------ (b) length


def function_lengths(path: Path) -> dict[str, int]:
    """``qualname`` -> lines of every function and method in ``path`` (nested ones included)."""
    lengths: dict[str, int] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                name = f"{prefix}{child.name}"
                lengths[name] = child.end_lineno - child.lineno + 1
                visit(child, f"{name}.<locals>.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(path.read_text()), "")
    return lengths


def test_no_function_over_80_lines():
    too_long = {
        f"{_relative(path)}:{name}": n
        for path in MODULES
        for name, n in function_lengths(path).items()
        if n > MAX_LINES
    }
    unlisted = {key: n for key, n in too_long.items() if key not in LONG_FUNCTIONS}
    assert not unlisted, f"functions over {MAX_LINES} lines (split them): {unlisted}"
    stale = sorted(set(LONG_FUNCTIONS) - set(too_long))
    assert not stale, f"LONG_FUNCTIONS names functions that are short now (drop them): {stale}"


def test_pointers_to_the_record_resolve():
    """Every ``docs/...`` path a module names exists, and every ``docs/design-measurements.md,
    "<heading>"`` pointer names a heading of that file."""
    record = REPO / "docs" / "design-measurements.md"
    headings = {
        line[3:].strip() for line in record.read_text().splitlines() if line.startswith("## ")
    }
    pointer = re.compile(r'design-measurements\.md,\s+"([^"]+)"')
    for path in MODULES:
        source = path.read_text()
        for target in _DOCS_PATH.findall(source):
            assert (REPO / target.rstrip(".,")).exists(), f"{_relative(path)} names {target}"
        for match in pointer.finditer(source):
            heading = " ".join(match.group(1).split())
            assert heading in headings, f"{_relative(path)} points to a missing {heading!r}"
