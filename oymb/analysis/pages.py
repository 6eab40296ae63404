"""A page of its own for every study (``docs/studies/<study>.md``).

REPORT.md states each result once, with its standing, and links here for the rest: a page is
written wholly from what the repository holds, so it cannot drift from the data. It quotes the
study file's own opening comment (what it asked, as fixed before it ran), lists its comparisons
from the findings (estimate, verdict, standing), then pastes every table and figure the study's
notebook wrote and links its executed notebook. Run ``python -m oymb.analysis.pages [--root data]
[--out docs/studies]``; ``--check`` only says whether the pages are as the code would write them.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from oymb.analysis.findings import findings, study_table
from oymb.analysis.report import to_markdown


@dataclass(frozen=True)
class Page:
    """A study's page: its title, kind, study file (None for the paper-scale reproduction), the
    prefix of the tables and figures its notebook writes and the notebooks that wrote them."""

    study: str
    title: str
    kind: str
    file: str | None
    prefix: tuple[str, ...]
    notebooks: tuple[str, ...]


PAGES = (
    Page(
        "paper",
        "The paper-scale reproduction",
        "paper-scale",
        None,
        ("results", "table1_", "table2_", "figure1", "figure3_", "figure4_", "robo_maze"),
        (
            "report",
            "figure1",
            "robo",
            "task-lunarlander",
            "task-mountaincar",
            "task-robo-easy",
            "task-robo-medium",
            "task-robo-hard",
        ),
    ),
    Page(
        "confirm",
        "The first confirmatory study",
        "confirmatory",
        "studies/confirm.toml",
        ("confirm_",),
        ("confirm",),
    ),
    Page(
        "sb3",
        "OYMB in Stable-Baselines3 (15-bit BitFlipping)",
        "exploratory",
        "studies/sb3.toml",
        ("sb3_",),
        ("sb3",),
    ),
    Page(
        "beyond",
        "Beyond the paper: tasks, lambda, HER's strategy and exploration",
        "exploratory",
        "studies/beyond.toml",
        ("study_",),
        ("study",),
    ),
    Page(
        "fidelity",
        "The paper's success rule at study scale",
        "exploratory",
        "studies/fidelity.toml",
        ("fidelity_",),
        ("fidelity",),
    ),
    Page(
        "why-pilot",
        "When and why: the pilot",
        "pilot",
        "studies/why-pilot.toml",
        ("why_pilot",),
        ("why_pilot",),
    ),
    Page(
        "why",
        "When and why OYMB helps",
        "exploratory",
        "studies/why.toml",
        (
            "why_verdicts",
            "why_crossing",
            "why_settings",
            "why_mountaincar",
            "why_gains",
            "why_ordering",
            "why_leads",
            "why_cost",
            "why_gain",
        ),
        ("why",),
    ),
    Page(
        "why-rule",
        "A rule for lambda (the capped rule)",
        "exploratory",
        "studies/why-rule.toml",
        ("why_rule_",),
        ("why_rule",),
    ),
    Page(
        "zoo",
        "rl-baselines3-zoo's FetchReach reproduced",
        "exploratory",
        "studies/zoo.toml",
        ("zoo_runs", "zoo_summary", "zoo_comparison", "zoo_time", "zoo_evaluations"),
        ("zoo",),
    ),
    Page(
        "zoo-maze-pilot",
        "The zoo's second task: the maze pilot",
        "pilot",
        "studies/zoo-maze-pilot.toml",
        ("zoo_maze_pilot_",),
        ("zoo_maze_pilot",),
    ),
    Page(
        "zoo-task-pilot",
        "The zoo's second task: two more candidates",
        "pilot",
        "studies/zoo-task-pilot.toml",
        ("zoo_task_pilot_",),
        ("zoo_task_pilot",),
    ),
    Page(
        "zoo-continuing-pilot",
        "The zoo's second task: the mazes without the end at the goal",
        "pilot",
        "studies/zoo-continuing-pilot.toml",
        ("zoo_continuing_pilot_",),
        ("zoo_continuing_pilot",),
    ),
    Page(
        "confirm-2",
        "The second confirmatory study",
        "confirmatory",
        "studies/confirm-2.toml",
        ("confirm_2_",),
        ("confirm_2",),
    ),
    Page(
        "zoo-compare",
        "OYMB against HER at the zoo's TQC FetchReach entry",
        "exploratory",
        "studies/zoo-compare.toml",
        ("zoo_compare_",),
        ("zoo_compare",),
    ),
    Page(
        "zoo-umaze",
        "OYMB against HER on PointMaze UMaze",
        "exploratory",
        "studies/zoo-umaze.toml",
        ("zoo_umaze_",),
        ("zoo_umaze",),
    ),
)
"""Every study with a page, in the order it was registered."""


def opening_comment(path: Path) -> str:
    """The first block of comment lines in a study file (its question, as fixed before it ran;
    after the ``[study]`` header where there is one)."""
    lines, started = [], False
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            started = True
            lines.append(line)
        elif started:
            break
    return "\n".join(lines)


def owner(name: str) -> Page | None:
    """The page a table or figure stem belongs to: the one with the longest prefix it starts with
    (``why_rule_verdicts`` is the rule study's, not the why-study's), or None (the findings')."""
    found = [(len(p), i) for i, spec in enumerate(PAGES) for p in spec.prefix if name.startswith(p)]
    return PAGES[max(found)[1]] if found else None


def _mine(name: str, page: Page) -> bool:
    return owner(name) is page


def page(spec: Page, table: pd.DataFrame, root: Path, repository: Path) -> str:
    """The Markdown of ``spec``'s page."""
    up = "../../"
    parts = [
        f"# {spec.title}",
        "",
        f"{'An' if spec.kind[0] in 'aeiou' else 'A'} {spec.kind} study"
        + (f" (`{spec.file}`)" if spec.file else "")
        + ". Written by "
        "`python -m oymb.analysis.pages` from the study file, `data/tables/findings.csv` and the "
        "tables and figures its notebook wrote; [REPORT.md](../../REPORT.md) states its results "
        "with their standing.",
        "",
    ]
    if spec.file:
        parts += [
            "## What it asked",
            "",
            "The study file's opening, as fixed before it ran:",
            "",
            "```toml",
            opening_comment(repository / spec.file),
            "```",
            "",
        ]
    rows = study_table(table, spec.study)
    if len(rows):
        parts += ["## Its comparisons", "", to_markdown(rows).rstrip("\n"), ""]
    tables = sorted(p for p in (root / "tables").glob("*.md") if _mine(p.stem, spec))
    if tables:
        parts += ["## Its tables", ""]
        for path in tables:
            parts += [f"`{path.stem}`", "", path.read_text().rstrip("\n"), ""]
    figures = sorted(p for p in (root / "figures").glob("*.png") if _mine(p.stem, spec))
    if figures:
        parts += ["## Its figures", ""]
        parts += [f"![{p.stem}]({up}{root.name}/figures/{p.name})" for p in figures] + [""]
    notebooks = [n for n in spec.notebooks if (root / "notebooks" / f"{n}.ipynb").exists()]
    if notebooks:
        parts += [
            "## Its notebooks",
            "",
            ", ".join(f"[{n}]({up}{root.name}/notebooks/{n}.ipynb)" for n in notebooks),
            "",
        ]
    return "\n".join(parts)


def pages(root: Path | str = "data", repository: Path | str = ".") -> dict[str, str]:
    """Every page's file name and text."""
    root, repository = Path(root), Path(repository)
    table = findings(root, repository)
    return {f"{spec.study}.md": page(spec, table, root, repository) for spec in PAGES}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m oymb.analysis.pages", description=__doc__.split("\n")[0])
    parser.add_argument("--root", default="data")
    parser.add_argument("--out", default="docs/studies")
    parser.add_argument("--check", action="store_true", help="only say which pages differ")
    args = parser.parse_args(argv)
    out = Path(args.out)
    stale = []
    for name, text in pages(args.root).items():
        path = out / name
        if not path.exists() or path.read_text() != text:
            stale.append(name)
            if not args.check:
                out.mkdir(parents=True, exist_ok=True)
                path.write_text(text)
    if args.check and stale:
        print(
            f"{out}: {', '.join(stale)} differ from what python -m oymb.analysis.pages writes",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
