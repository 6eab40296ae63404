"""REPORT.md answers first and says what its tables show: every interval it or README.md quotes
is a row of a table in data/tables/ as that table prints it, and no line outside the provenance
table tells the project's history."""

import re

import pytest
from committed_helpers import DATA, ROOT

NUMBER = r"-?\d[\d.]*(?:e[+-]\d+)?"
INTERVAL = re.compile(rf"({NUMBER})x? \[({NUMBER}), ({NUMBER})\]")
"""A quoted estimate with its interval, "1.07x [1.05, 1.09]" or "0.545 [0.524, 0.565]"."""
PAIR = re.compile(rf"\bHER ({NUMBER}), (?:OYMB|PER) ({NUMBER})\b")
"""Two quoted means, the baseline's first: "HER 49.6, OYMB 15.6"."""
HASH = re.compile(r"\b(?=[0-9a-f]*\d)(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}\b")
HISTORY = re.compile(r"this round|\brounds\b|session", re.I)


def table_rows() -> list[list[str]]:
    """Every row of every Markdown table the notebooks wrote, as its cells print."""
    rows = []
    for path in sorted((DATA / "tables").glob("*.md")):
        for line in path.read_text().splitlines()[2:]:
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows


ROWS = table_rows()


def shown(values: tuple[str, ...]) -> bool:
    """Whether some table row prints ``values`` in consecutive columns."""
    n = len(values)
    return any(list(values) == row[i:i + n] for row in ROWS for i in range(len(row) - n + 1))


def report() -> list[str]:
    return (ROOT / "REPORT.md").read_text().splitlines()


def outside_provenance(lines: list[str]) -> list[tuple[int, str]]:
    start = lines.index("### Provenance")
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("#")), len(lines))
    return [(i + 1, line) for i, line in enumerate(lines) if not start <= i < end]


def test_the_first_40_lines_hold_the_answer_table_and_what_it_means():
    lines = report()
    start = lines.index("## The answer")
    assert start < 10
    table = [i for i in range(start, 40) if lines[i].startswith("| ")]
    assert 3 <= len(table) - 1 <= 15  # the header and at most 15 rows
    meaning = next(i for i in range(start, 40) if lines[i].startswith("**For someone choosing"))
    end = next(i for i in range(meaning, len(lines)) if not lines[i].strip())
    assert end - meaning <= 5 and end < 40
    assert lines.index("## The paper's five claims") > end


@pytest.mark.parametrize("doc", ["REPORT.md", "README.md"])
def test_every_quoted_interval_and_pair_of_means_is_a_table_row(doc):
    text = " ".join((ROOT / doc).read_text().split())
    intervals, pairs = INTERVAL.findall(text), PAIR.findall(text)
    assert len(intervals) >= (50 if doc == "REPORT.md" else 2)
    for values in intervals + pairs:
        assert shown(values), f"{doc} quotes {values}, which no table in data/tables/ prints"


def test_no_line_outside_the_provenance_table_names_a_commit_or_tells_history():
    for number, line in outside_provenance(report()):
        assert not HASH.search(line), f"REPORT.md:{number} names a commit: {line}"
        assert not HISTORY.search(line), f"REPORT.md:{number} tells history: {line}"


def test_the_checks_catch_what_they_are_for():
    assert not shown(("1.16", "0.93", "1.46")) and shown(("1.16", "0.93", "1.45"))
    assert INTERVAL.findall("OYMB 0.314x [0.161, 0.641], and") == [("0.314", "0.161", "0.641")]
    assert PAIR.findall("(HER 49.6, OYMB 15.6;") == [("49.6", "15.6")]
    assert HASH.search("at `8fc6884`") and not HASH.search("a decade of 2000 seeds, ba")
    assert HISTORY.search("as in rounds 1 and 2") and not HISTORY.search("round(B x lambda)")
