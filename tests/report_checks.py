"""Numbers in prose checked by what they refer to (``tests/test_report_text.py``).

A Markdown text is cut into blocks (a paragraph, a list item, a table row) and sentences. Each
sentence's references are the findings keys (``study/cell:variant/baseline``), cell names and
table names it holds in backticks (a cell name may also stand bare). What it quotes is then
checked against the rows it refers to, or against every findings row and table where it names
none:

- an estimate with its interval, "1.07x [1.05, 1.09]", and a bare ratio, "1.07x", must be a
  referred-to row's as the tables print it;
- a verdict word beside one row must be that row's verdict;
- an exploratory row must be stated with "exploratory" and its standing (findings);
- "the most / largest ..." must be the largest ratio of its study's rows of that verdict and agent;
- a range "A to B" must hold every row of the endpoints' hypothesis and agent;
- "every ... hurts" and "no ... is decided" must hold for every row the paragraph cites (and, for
  the latter, every row of the tables those come from);
- "HER N in M runs" must be a row of M runs whose HER total is N;
- a percentage, a time or a decimal must be printed by the table or row the sentence names (a
  threshold, 95%, 90%, 80% or 50%, needs none, unless the sentence says it was reached).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from oymb.analysis import findings as findings_table

NUMBER = r"\d[\d,]*(?:\.\d+)?(?:e[+-]?\d+)?"
INTERVAL = re.compile(rf"(?<![\w.])({NUMBER})x? \[({NUMBER}), ({NUMBER})\]")
RATIO = re.compile(rf"(?<![\w.\[])({NUMBER})x\b(?! \[)")
COUNT = re.compile(r"\b(HER|OYMB)\b[^.;]{0,20}?\b(once|twice|never|\d+) in (\d+) runs\b")
PERCENT = re.compile(rf"(?<![\w.])({NUMBER})%")
TIME = re.compile(rf"(?<![\w.])({NUMBER}) ?(s|seconds|minutes|hours|job-hours)\b")
VERDICTS = ("at least as well", "helps", "hurts", "inconclusive")
VERDICT = re.compile(r"\b(at least as well|helps?|hurts?|inconclusive)\b")
SUPERLATIVE = re.compile(r"(?<!at )\b(most|largest|highest|biggest|smallest|least|lowest)\b")
EVERY = re.compile(r"\b(every|all|each)\b[^.;:]*?\b(hurts|helps)\b")
NONE_DECIDED = re.compile(r"\b(no|none|nothing)\b[^.;]*?\bdecide[sd]?\b", re.I)
DECIMAL = re.compile(
    r"(?<![\w.\[-])(\d+\.\d+)(?![\w.%\]-]| ?x\b| \[| ?(?:s|seconds|minutes|hours|job-hours)\b)"
)
RANGE = re.compile(rf"({NUMBER})x(?: \[{NUMBER}, {NUMBER}\])? to ({NUMBER})x")
SENTENCE = re.compile(r"(?<=[.;!?])\s+(?=[A-Z(*\"`])")
TICKED = re.compile(r"`([^`]+)`")


SETTINGS = (0.25, 0.9, 0.05, 0.75, 0.5, 0.1, 0.2, 1.0, 0.99, 0.95, 0.98, 0.02, 2.0)
"""Numbers that are settings or thresholds the text defines (lambda, the margin, alpha,
gamma, epsilon), not results: they need no source."""


@dataclass(frozen=True)
class Problem:
    line: int
    kind: str
    text: str

    def __str__(self) -> str:
        return f"line {self.line}: {self.kind}: {self.text[:240]}"


def fmt(value) -> str:
    """A value as the tables print it (``oymb.analysis.findings.number``, on a number)."""
    return findings_table.number(float(value))


def estimate_of(row) -> tuple[str, str, str]:
    """A findings row's ratio and interval as the tables print them."""
    return fmt(row.ratio), fmt(row.ratio_ci_low), fmt(row.ratio_ci_high)


def plain(number: str) -> str:
    """A quoted number as the tables would print it ("1,234" is 1.23e+03)."""
    return fmt(float(number.replace(",", "")))


def table_cells(tables: Path) -> dict[str, list[list[str]]]:
    """Every Markdown table the notebooks wrote, by its stem: its rows as their cells print."""
    found = {}
    for path in sorted(tables.glob("*.md")):
        found[path.stem] = [
            [c.strip() for c in line.strip().strip("|").split("|")]
            for line in path.read_text().splitlines()[2:]
        ]
    return found


def blocks(text: str) -> list[tuple[int, str, bool]]:
    """(first line, text, is a table row) for every paragraph, list item and table row outside
    code, headings, images and comments."""
    out, current, start, fenced = [], [], 0, False

    def flush():
        if current:
            out.append((start, "\n".join(current), False))
            current.clear()

    for number, line in enumerate(text.splitlines(), 1):
        stripped = line.strip()
        if stripped.startswith("```"):
            fenced = not fenced
            flush()
            continue
        if fenced or stripped.startswith(("#", "![", "<!--")) or not stripped:
            flush()
            continue
        if stripped.startswith("|"):
            flush()
            if not set(stripped) <= set("|-: "):
                out.append((number, stripped, True))
            continue
        if re.match(r"([-*]|\d+\.) ", stripped):
            flush()
        if not current:
            start = number
        current.append(stripped)
    flush()
    return out


class Checker:
    """The checks of the module docstring, against ``findings`` and the tables in ``tables``."""

    def __init__(self, findings: pd.DataFrame, tables: Path, strict: bool = True):
        self.findings = findings
        self.strict = strict
        """Whether percentages, times and decimals need a source too (REPORT and the study pages;
        README's numbers are settings and commands)."""
        self.tables = table_cells(tables)
        self.printed = {tuple(row) for rows in self.tables.values() for row in rows}
        self.values = {c for rows in self.tables.values() for row in rows for c in row}
        self.cells = set(findings.cell)
        self.settings = {fmt(v) for v in SETTINGS}
        self.keys = set(findings.key)

    def references(self, text: str) -> pd.DataFrame | None:
        """The findings rows a sentence names (by key, else by cell), or None where it names none."""
        ticked = TICKED.findall(text)
        keys = [t for t in ticked if t in self.keys]
        if keys:
            return self.findings[self.findings.key.isin(keys)]
        bare = re.sub(r"`[^`]*`", " ", text)
        words = set(re.findall(r"[A-Za-z][\w.-]*\d[\w.-]*|[A-Z]-[\w.-]+", bare)) | set(ticked)
        cells = [w.rstrip(".") for w in words if w.rstrip(".") in self.cells]
        studies = [t.split("/")[0] for t in ticked if "/" in t]
        if cells:
            rows = self.findings[self.findings.cell.isin(cells)]
            return rows[rows.study.isin(studies)] if studies and rows.study.isin(studies).any() else rows
        return None

    def named_tables(self, text: str) -> list[str]:
        return [t for t in TICKED.findall(text) if t in self.tables]

    def check(self, text: str) -> list[Problem]:
        problems = []
        for line, block, is_row in blocks(text):
            if is_row:
                cells = tuple(c.strip() for c in block.strip("|").split("|"))
                if cells in self.printed or "key" in cells:
                    continue  # a row of a table the code wrote, pasted, or a rendered table's header
                keyed = [c for c in cells if c in self.keys]
                if keyed:  # a rendered findings row: its own key is its last
                    self.keyed_row(cells, keyed[-1], line, problems)
                    continue
                sentences = [block]
            else:
                sentences = SENTENCE.split(block)
            cited = []
            offset = 0
            for sentence in sentences:
                at = line + block[: block.find(sentence, offset)].count("\n") if not is_row else line
                offset = block.find(sentence, offset) + len(sentence)
                cited.extend(self.sentence(sentence, at, problems, block if not is_row else sentence))
            self.paragraph(block, line, cited, problems)
        return problems

    def keyed_row(self, cells: tuple[str, ...], key: str, line: int, problems: list[Problem]) -> None:
        """A table row that names its findings row by key must print that row's estimate, verdict and
        standing."""
        row = self.findings[self.findings.key == key].iloc[0]
        text = " | ".join(cells)
        estimate = estimate_of(row)
        shown = [tuple(plain(v) for v in found) for found in INTERVAL.findall(text)]
        if row.ratio_ci_low == row.ratio_ci_low and estimate not in shown:
            problems.append(Problem(line, "interval", f"{key}'s row does not print {estimate}: {text}"))
        if row.verdict not in cells:
            problems.append(Problem(line, "verdict", f"{key} is {row.verdict}: {text}"))
        if row.standing and not any(row.standing in c for c in cells):
            problems.append(Problem(line, "standing", f"{key} is {row.standing}: {text}"))

    def sentence(self, text: str, line: int, problems: list[Problem], block: str):
        flat = " ".join(text.split())
        named = self.references(flat)
        pool = self.findings if named is None else named
        matched = []

        def problem(kind, message):
            problems.append(Problem(line, kind, f"{message}: {flat}"))

        quoted = INTERVAL.findall(flat)
        tables = self.named_tables(flat)
        for values in quoted:
            estimate = tuple(plain(v) for v in values)
            rows = pool[[e == estimate for e in [estimate_of(r) for r in pool.itertuples()]]]
            shown = f"{values[0]}x [{values[1]}, {values[2]}]"
            if len(rows):
                matched.append(rows)
            elif tables and self._printed(estimate, tables):
                continue
            elif named is not None:
                problem("interval", f"{shown} is not the row it names")
            elif not self._printed(estimate):
                problem("interval", f"{shown} is in no table")
        for value in RATIO.findall(flat):
            rows = pool[[fmt(r) == plain(value) for r in pool.ratio]]
            if len(rows):
                matched.append(rows)
            elif plain(value) not in self.values:
                problem("ratio", f"{value}x is in no table")
            elif named is not None:
                problem("ratio", f"{value}x is not a ratio of the row it names")
        rows = pd.concat(matched).drop_duplicates("key") if matched else pool.iloc[:0]
        if named is not None and not len(rows) and (quoted or RATIO.search(flat)):
            rows = named
        words = {
            w if w.endswith("s") or w.startswith(("at", "in")) else w + "s" for w in VERDICT.findall(flat)
        }
        if len(rows) and words:
            verdicts = set(rows.verdict)
            wrong = (
                words - verdicts - {"at least as well"}
                if len(verdicts) > 1
                else (words if verdicts.isdisjoint(words) else set())
            )
            if wrong:
                problem("verdict", f"says {sorted(wrong)}; the row says {sorted(verdicts)}")
        for r in rows[rows.kind != "confirmatory"].itertuples():
            context = flat + " " + " ".join(block.split())
            if "exploratory" not in context and r.kind == "exploratory" or r.standing not in context:
                problem("standing", f"{r.key} ({r.kind}, {r.standing}) is stated without its standing")
        word = SUPERLATIVE.search(flat)
        if word and len(rows):
            for r in rows.itertuples():
                peers = self.findings[
                    (self.findings.study == r.study)
                    & (self.findings.verdict == r.verdict)
                    & (self.findings.agent == r.agent)
                ].ratio.dropna()
                low = word.group(1) in ("smallest", "least", "lowest")
                extreme = peers.min() if low else peers.max()
                if fmt(r.ratio) not in (fmt(peers.min()), fmt(peers.max())):
                    problem(
                        "superlative",
                        f"{fmt(r.ratio)}x is not the {word.group(1)} of its study's "
                        f"'{r.verdict}' rows ({fmt(extreme)}x)",
                    )
        for low, high in RANGE.findall(flat):
            ends = pool.assign(
                family=[task.split("-")[0] if task.startswith("bitflip") else task for task in pool.task]
            )
            ends = ends[[fmt(x) in (plain(low), plain(high)) for x in ends.ratio]]
            for (study, hypothesis, variant, baseline, agent, family), end in ends.groupby(
                ["study", "hypothesis", "variant", "baseline", "agent", "family"]
            ):
                if {fmt(x) for x in end.ratio} != {plain(low), plain(high)}:
                    continue  # the two ends are not one group's
                group = self.findings[
                    (self.findings.study == study)
                    & (self.findings.hypothesis == hypothesis)
                    & (self.findings.variant == variant)
                    & (self.findings.baseline == baseline)
                    & (self.findings.agent == agent)
                    & (self.findings.metric == "final_successes")
                    & self.findings.task.str.startswith(family)
                ]
                outside = group[
                    (group.ratio < float(low.replace(",", "")) * 0.995)
                    | (group.ratio > float(high.replace(",", "")) * 1.005)
                ]
                if len(outside):
                    problem(
                        "range",
                        f"{low}x to {high}x leaves out {', '.join(fmt(x) + 'x' for x in outside.ratio)}",
                    )
        for variant, count, runs in COUNT.findall(flat):
            n = {"once": 1, "twice": 2, "never": 0}.get(count) or int(count)
            column = "baseline_mean" if variant == "HER" else "variant_mean"
            candidates = pool[
                (pool.runs == int(runs))
                & ((pool.baseline == "her") if variant == "HER" else (pool.variant == "oymb"))
            ]
            if len(candidates) and not any(abs(m * int(runs) - n) < 0.5 for m in candidates[column]):
                totals = sorted({round(m * int(runs)) for m in candidates[column]})
                problem("count", f"{variant} {count} in {runs} runs; rows of {runs} runs give {totals}")
        sourced = bool(tables) or named is not None or "`make bench`" in flat
        values = {c for t in tables for row in self.tables[t] for c in row} | (
            {
                fmt(v)
                for v in pool[
                    ["baseline_mean", "variant_mean", "ratio", "ratio_ci_low", "ratio_ci_high", "p_holm"]
                ]
                .to_numpy()
                .ravel()
            }
            if named is not None
            else set()
        )
        for number in PERCENT.findall(flat) if self.strict else ():
            reached = re.search(
                rf"\b(reach|reached|reaches|held|holds|hold)\b[^.;]{{0,30}}?(?<![\w.]){number}%", flat
            )
            if number in ("95", "90", "80", "50") and (sourced or not reached):
                continue  # the intervals' level, the success rate the pilots ask for, the power
            if not sourced:
                problem("percent", f"{number}% names no table or row it is read from")
            elif not {plain(number), fmt(float(number.replace(",", "")) / 100)} & values:
                problem("percent", f"{number}% is not in the table or row it names")
        for number, unit in TIME.findall(flat) if self.strict else ():
            if not sourced:
                problem("time", f"{number} {unit} names no table or row it is read from")
            elif plain(number) not in values:
                problem("time", f"{number} {unit} is not in the table or row it names")
        for number in DECIMAL.findall(flat) if self.strict else ():
            if not sourced and plain(number) not in self.settings:
                problem("number", f"{number} names no table or row it is read from")
            elif sourced and plain(number) not in values and plain(number) not in self.settings:
                problem("number", f"{number} is not in the table or row it names")
        return [rows] if len(rows) else []

    def paragraph(self, block: str, line: int, cited: list[pd.DataFrame], problems: list[Problem]) -> None:
        flat = " ".join(block.split())
        rows = pd.concat(cited).drop_duplicates("key") if cited else self.findings.iloc[:0]
        every = EVERY.search(flat)
        if every and len(rows):
            other = rows[rows.verdict != every.group(2)]
            if len(other):
                problems.append(
                    Problem(
                        line,
                        "every",
                        f"'{every.group(0)[:60]}' but the paragraph cites "
                        f"{', '.join(other.key)} ({', '.join(other.verdict)})",
                    )
                )
        if NONE_DECIDED.search(flat) and len(rows):
            tables = self.findings[
                self.findings.table.isin(set(rows.table)) & self.findings.study.isin(set(rows.study))
            ]
            decided = tables[tables.verdict != "inconclusive"]
            if len(decided):
                problems.append(
                    Problem(
                        line,
                        "none decided",
                        f"'{NONE_DECIDED.search(flat).group(0)[:60]}' but "
                        f"{', '.join(decided.key)} is {decided.verdict.iloc[0]}",
                    )
                )

    def _printed(self, estimate: tuple[str, ...], tables: list[str] | None = None) -> bool:
        """Whether some table (of ``tables``, else any) prints ``estimate`` in consecutive columns."""
        n = len(estimate)
        return any(
            list(estimate) == row[i : i + n]
            for name in (tables or self.tables)
            for row in self.tables[name]
            for i in range(len(row) - n + 1)
        )
