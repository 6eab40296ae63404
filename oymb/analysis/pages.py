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
    """A study's page: its name, title, kind, study file (None for the paper-scale reproduction),
    the tables and figures its notebook writes and the notebooks that wrote them."""

    study: str
    title: str
    kind: str
    file: str | None
    tables: tuple[str, ...]
    figures: tuple[str, ...]
    notebooks: tuple[str, ...]


PAPER = Page(
    "paper",
    "The paper-scale reproduction",
    "paper-scale",
    None,
    ("results", "table1_lidar", "table2_hyperparameters"),
    (
        "figure1",
        "figure3_lunarlander",
        "figure3_mountaincar",
        "figure4_robo-easy",
        "figure4_robo-medium",
        "figure4_robo-hard",
        "robo_maze",
    ),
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
)
"""The paper-scale reproduction, which has no study file: what ``make reproduce`` writes."""


def title(path: Path) -> str:
    """A study's title: its file's opening sentence, up to its first colon or parenthesis (after
    the colon where the sentence opens with its kind)."""
    first = opening_comment(path).lstrip("# ").split("\n")[0].split("(")[0]
    head, _, rest = first.partition(":")
    named = rest if head.strip().lower() in ("exploratory", "confirmatory", "pilot") else head
    named = named.strip().rstrip(".")
    return named[:1].upper() + named[1:] if named else path.stem


def study_pages(repository: Path | str = ".") -> tuple[Page, ...]:
    """Every study's page, from its header (``oymb.experiments.studies``), after the paper-scale one."""
    from oymb.experiments.studies import study_headers

    return (
        PAPER,
        *(
            Page(
                h.name,
                title(h.path),
                h.kind,
                str(h.path.relative_to(Path(repository))),
                h.tables,
                h.figures,
                (h.prefix,),
            )
            for h in study_headers(Path(repository) / "studies")
        ),
    )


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
    tables = [root / "tables" / f"{t}.md" for t in spec.tables if (root / "tables" / f"{t}.md").exists()]
    if tables:
        parts += ["## Its tables", ""]
        for path in tables:
            parts += [f"`{path.stem}`", "", path.read_text().rstrip("\n"), ""]
    figures = [
        root / "figures" / f"{f}.png" for f in spec.figures if (root / "figures" / f"{f}.png").exists()
    ]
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
    return {f"{spec.study}.md": page(spec, table, root, repository) for spec in study_pages(repository)}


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
