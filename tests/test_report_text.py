"""REPORT.md, README.md and the study pages say what the findings say: every number, interval,
verdict and standing they quote is checked against the row it refers to (``report_checks``), the
findings table is what the code computes from the committed tables, and the rendered parts are
what the code renders now."""

import re
import subprocess

import numpy as np
import pandas as pd
import pytest
from committed_helpers import DATA, ROOT
from report_checks import Checker

from oymb.analysis import findings as findings_module
from oymb.analysis import pages as pages_module

FILED_AT = "00535da"
"""The commit at which the findings issue was filed: its REPORT and README held the contradictions
the checks must find."""


@pytest.fixture(scope="module")
def table() -> pd.DataFrame:
    return findings_module.findings(DATA, ROOT)


@pytest.fixture(scope="module")
def committed() -> pd.DataFrame:
    found = pd.read_csv(DATA / "tables" / "findings.csv")
    text = ["standing", "retested_by", "predicted", "settings"]
    return found.assign(**{c: found[c].fillna("") for c in text})


@pytest.fixture(scope="module")
def checker(committed) -> Checker:
    return Checker(committed, DATA / "tables")


def report() -> str:
    return (ROOT / "REPORT.md").read_text()


def test_the_findings_table_is_what_the_code_computes_from_every_study(table, committed):
    assert list(table.columns) == list(committed.columns)
    assert list(table.key) == list(committed.key)
    for column in table.columns:
        if pd.api.types.is_numeric_dtype(committed[column]):
            np.testing.assert_allclose(
                table[column].astype(float), committed[column], rtol=1e-9, equal_nan=True, err_msg=column
            )
        else:
            assert list(table[column].fillna("")) == list(committed[column]), column
    assert set(table.kind) <= set(findings_module.KINDS)
    exploratory = table[table.kind != "confirmatory"]
    assert exploratory.standing.str.match(
        r"confirmed|not replicated|contradicted|retested: |not yet retested"
    ).all()
    assert set(table[table.kind == "confirmatory"].standing) <= {"confirmed", "not confirmed", "contradicted"}


def test_a_lead_is_retested_only_by_a_later_registered_comparison_of_its_own_settings(table):
    by_key = table.set_index("key")
    for row in table[table.retested_by != ""].itertuples():
        later = by_key.loc[row.retested_by]
        assert later.kind == "confirmatory" and later.question == row.question
        assert (later.variant, later.baseline, later.metric) == (row.variant, row.baseline, row.metric)
    # what a registered study's header says it retests is found, wherever it ran the earlier
    # cell's own settings on the same variants (not a cell planned from a stand-in, nor a
    # prediction on a setting that never ran)
    from oymb.experiments.studies import study_headers

    declared = 0
    for header in study_headers(ROOT / "studies"):
        for cell, source in header.retests.items():
            study, earlier_cell = source.split("/", 1)
            mine = table[(table.study == header.name) & (table.cell == cell)]
            for row in table[(table.study == study) & (table.cell == earlier_cell)].itertuples():
                same = mine[
                    (mine.variant == row.variant)
                    & (mine.baseline == row.baseline)
                    & (mine.metric == row.metric)
                    & (mine.question == row.question)
                ]
                if len(same):
                    declared += 1
                    assert (
                        row.retested_by == same.key.iloc[-1]
                        or by_key.loc[row.retested_by].order > same.order.iloc[-1]
                    ), row.key
    assert declared >= 10


def test_the_standing_of_a_retested_lead_follows_its_retest():
    standing = findings_module.retest_standing
    assert standing("hurts", "confirmed", "hurts") == "confirmed"
    assert standing("helps", "not confirmed", "inconclusive") == "not replicated"
    assert standing("helps", "contradicted", "hurts") == "contradicted"
    assert standing("helps", "confirmed", "at least as well") == "retested: at least as well"
    assert standing("inconclusive", "not confirmed", "inconclusive") == "retested: inconclusive"
    assert findings_module.outcome("does not help", "inconclusive") == "not confirmed"
    assert findings_module.outcome("at least as well", "helps") == "confirmed"


def test_report_blocks_and_study_pages_are_what_the_code_renders(table):
    text = report()
    assert findings_module.rendered(text, table) == text, (
        "python -m oymb.analysis.findings --render REPORT.md"
    )
    for name, page in pages_module.pages(DATA, ROOT).items():
        path = ROOT / "docs" / "studies" / name
        assert path.exists() and path.read_text() == page, f"python -m oymb.analysis.pages rewrites {name}"


def test_make_findings_has_nothing_to_do_in_a_checkout():
    """The findings job's committed record matches the tables, study files, REPORT.md and pages as
    they are: a fresh clone's ``make reproduce`` renders nothing (run ``make findings`` after editing
    REPORT.md and commit its record)."""
    found = subprocess.run(["make", "-n", "-s", "findings"], cwd=ROOT, capture_output=True, text=True)
    assert found.returncode == 0, found.stderr
    assert "oymb.analysis.findings" not in found.stdout, found.stdout + found.stderr


def test_the_answer_is_rendered_from_the_findings_one_comparison_per_row(table):
    lines = report().splitlines()
    start = lines.index("<!-- findings:answer -->")
    end = lines.index("<!-- /findings -->", start)
    rows = [line for line in lines[start + 3 : end]]
    answer = findings_module.answer(table)
    assert len(rows) == len(answer) and len(answer) >= 40
    for line, key in zip(rows, answer.key):
        assert line.endswith(f"| {key} |") and len(re.findall(r"x \[|no ratio", line)) == 1


@pytest.mark.parametrize(
    "doc", ["REPORT.md", "README.md"] + [f"docs/studies/{p.study}.md" for p in pages_module.study_pages(ROOT)]
)
def test_every_number_verdict_and_standing_checks_against_its_row(committed, doc):
    checker = Checker(committed, DATA / "tables", strict=doc != "README.md")
    problems = checker.check((ROOT / doc).read_text())
    assert not problems, "\n".join(map(str, problems[:20]))


def test_report_is_short_and_defines_its_terms_before_using_them():
    text = report()
    lines = text.splitlines()
    assert len(lines) <= 500
    terms = lines.index("## Terms")
    end = next(i for i in range(terms + 1, len(lines)) if lines[i].startswith("## "))
    assert end < 80 and lines.index("## The answer") == end
    defined = "\n".join(lines[terms:end])
    before = "\n".join(lines[:terms])
    for term in (
        "lockstep",
        "SB3 agent",
        "the box",
        "real part",
        "relabelled part",
        "lambda",
        "capped rule",
        "paper's success rule",
        "task rule",
        '"final"',
        '"future"',
        "Lead",
        "gentle LunarLander",
        "Pinned kernels",
        "at least as well",
        "0.9 margin",
        "decision rule",
    ):
        assert term in defined, term
        assert term.lower() not in before.lower(), f"{term} is used before Terms defines it"
    assert not re.search(r"\bthe rule\b", text), 'one name per meaning: "the rule" names none'
    reader = next(i for i, line in enumerate(lines) if line.startswith("**For someone choosing"))
    assert lines.index("", reader) - reader <= 5 and reader < lines.index("## The paper's five claims")


HASH = re.compile(r"\b(?=[0-9a-f]*\d)(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}\b")
HISTORY = re.compile(r"\b(earlier|since|made again|first ran|extended|now|this round|rounds|session)\b", re.I)


def test_no_line_outside_provenance_names_a_commit_or_tells_history():
    """Commits are named in the provenance table only; the project's history is told in the study
    log only."""
    lines = report().splitlines()
    provenance, log = lines.index("### Provenance"), lines.index("### Study log")
    for number, line in enumerate(lines, 1):
        if provenance < number <= log:
            continue
        assert not HASH.search(line), f"REPORT.md:{number} names a commit: {line}"
        if number <= provenance:
            assert not HISTORY.search(line), f"REPORT.md:{number} tells history: {line}"


def filed(doc: str) -> str:
    return subprocess.run(
        ["git", "show", f"{FILED_AT}:{doc}"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout


FILED_CONTRADICTIONS = [
    ("count", "HER once in 15 runs"),
    ("range", "1.14x to 91.9x"),
    ("none decided", "No lambda decides"),
    ("none decided", 'no comparison against "future" is decided'),
    ("standing", "The lockstep trainer at SB3's settings is inconclusive on both"),
    ("standing", "on Robo medium the paper's DQN gains"),
    ("every", "every part and dose of the box hurts"),
    ("time", "527 s"),
    ("percent", "4.3%"),
    ("number", "0.91 under HER"),
    ("percent", "the PointMazes reached 90% and did not hold it"),
    ("number", "batch share 0.223, 0.193, 0.169 and 0.138"),
    ("number", "HER's batches are sparsest on MountainCar (0.00214)"),
    ("number", "The other candidates order it less (|rho| at most 0.191)"),
]
"""What the findings issue listed as contradicted by a table, as the checks report it in the REPORT
it was filed against (with README's "35.6x" below). The three sections that read one rank
correlation three ways are each reported for numbers that name no table they come from: that they
contradict each other is a judgement across sections the checks cannot make, and REPORT now quotes
the rho once, with its table."""


def test_the_checks_find_the_contradictions_the_issue_listed(committed):
    strict = Checker(committed, DATA / "tables")
    problems = strict.check(filed("REPORT.md"))
    for kind, text in FILED_CONTRADICTIONS:
        assert any(p.kind == kind and text in p.text for p in problems), (kind, text)
    readme = Checker(committed, DATA / "tables", strict=False).check(filed("README.md"))
    assert any(p.kind == "superlative" and "35.6x" in p.text for p in readme)


def test_the_checks_fail_where_a_number_verdict_or_standing_is_wrong(checker):
    good = "OYMB hurts on MountainCar, 0.314x [0.161, 0.641] (`confirm/V-mountaincar:oymb/her`)."
    assert not checker.check(good)
    assert [p.kind for p in checker.check(good.replace("0.641", "0.642"))] == ["interval"]
    assert [p.kind for p in checker.check(good.replace("hurts", "helps"))] == ["verdict"]
    lead = "SB3's DQN hurts on Robo medium, 0.117x [0.0569, 0.231] (`why/X-sb3-robo:oymb/her`)"
    assert [p.kind for p in checker.check(lead + ".")] == ["standing"]
    assert not checker.check(lead + " (exploratory, not yet retested).")
    assert [p.kind for p in checker.check("It helps by 0.3 on MountainCar.")] == ["number"]
    row = (
        "| hurts | mountaincar | x | x | 0.314x [0.161, 0.641] | 20 | helps | confirmed | - "
        "| confirm/V-mountaincar:oymb/her |"
    )
    assert [p.kind for p in checker.check(row)] == ["standing"]
