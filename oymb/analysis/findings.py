"""What the project knows, in one table: every comparison every study judged, with its standing.

Each study's notebook writes its verdicts to ``data/tables/`` (recomputed from the committed
cells by the committed-data tests); this module gathers them into ``findings.{csv,md}``, one row
per comparison, and adds what no single study can say alone: its **standing**.

- A registered (confirmatory) comparison is judged against what its hypothesis predicted:
  ``confirmed``, ``not confirmed`` or ``contradicted`` (``outcome``).
- An exploratory, pilot or paper-scale comparison is a lead until a registered comparison retests
  it (the same variants, by the same metric, at the settings of an earlier cell that the later
  study names as its source): ``confirmed``, ``not replicated`` or ``contradicted`` by that
  comparison, else ``not yet retested``.

REPORT.md's answer and open questions are rendered from this table (``render``), so a result's
current status lives in one place. Run ``python -m oymb.analysis.findings [--root data]
[--render REPORT.md ...]``.
"""

from __future__ import annotations

import argparse
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from oymb.analysis.report import to_markdown, write_table

KINDS = ("confirmatory", "exploratory", "pilot", "paper-scale")


@dataclass(frozen=True)
class Source:
    """A study whose verdict tables feed the findings: its name, kind, study file (None for the
    paper-scale results) and the tables (stems under ``tables/``) that hold its comparisons."""

    study: str
    kind: str
    file: str | None
    tables: tuple[str, ...]


VERDICTS_TABLES = {
    "beyond": ("study_verdicts", "study_lambda", "study_future", "study_epsilon_horizon"),
    "sb3": ("sb3_bitflip",),
}
"""Which of a study's tables (its header's ``tables``) hold its own judged comparisons, where that
is not ``<prefix>_verdicts``, ``<prefix>_hypotheses`` (the generic notebook's judgement of a
study's own hypotheses) or ``<prefix>_comparison``: the others restate those
rows beside what they read (the why-study's family tables) or judge nothing."""

PAPER = Source("paper", "paper-scale", None, ("results",))
"""The paper-scale reproduction: no study file; its five tasks' comparisons are ``results``."""


def committed_at(path: Path) -> int:
    """When ``path`` was first committed (seconds since the epoch), so that studies stand in the
    order they were fixed; 0 outside a git checkout."""
    import subprocess

    found = subprocess.run(
        ["git", "log", "--diff-filter=A", "--format=%ct", "--", path.name],
        cwd=path.parent,
        capture_output=True,
        text=True,
    ).stdout.split()
    return int(found[-1]) if found else 0


def sources(repository: Path | str = ".") -> tuple[Source, ...]:
    """Every study with comparisons, from its header (``oymb.experiments.studies``: its kind), in
    the order the study files were committed, after the paper-scale reproduction."""
    from oymb.experiments.studies import study_headers

    repository = Path(repository)
    found = []
    for header in study_headers(repository / "studies"):
        judged = {f"{header.prefix}_{name}" for name in ("verdicts", "hypotheses", "comparison")}
        own = VERDICTS_TABLES.get(header.name) or tuple(t for t in header.tables if t in judged)
        if own:
            found.append(
                (
                    committed_at(header.path),
                    header.name,
                    Source(header.name, header.kind, str(header.path.relative_to(repository)), own),
                )
            )
    return (PAPER, *(source for *_, source in sorted(found, key=lambda f: f[:2])))


PREDICTED = {
    ("confirm", "per", "her"): "does not help",
}
"""What a registered comparison of the first confirmatory study predicted where it is not "helps"
(its rivals hypothesis: prioritised replay does not help HER, the paper's remark)."""

COLUMNS = [
    "key",
    "study",
    "kind",
    "family",
    "hypothesis",
    "cell",
    "task",
    "agent",
    "settings",
    "variant",
    "baseline",
    "metric",
    "claim",
    "runs",
    "baseline_mean",
    "variant_mean",
    "ratio",
    "ratio_ci_low",
    "ratio_ci_high",
    "p_holm",
    "verdict",
    "predicted",
    "standing",
    "retested_by",
    "runs_to_settle",
]

METRIC = "final_successes"
"""The metric of a comparison whose table names none: each run's final cumulative real-goal
successes (for an SB3 or zoo run, its training successes within the step budget)."""


UNJUDGED = ("runs", "seed", "first_run", "variants", "eval_every", "eval_episodes", "eval_freq")
"""Settings that decide no run's training: two cells that differ only in these ask one question."""


def signature(config) -> str:
    """What a cell's runs are trained with, whatever they are called: two comparisons of the same
    variants whose cells have one signature ask the same question, on different seeds."""
    settings = config.read_settings()
    return repr(sorted((k, repr(v)) for k, v in settings.items() if k not in UNJUDGED))


def _agent(cell) -> tuple[str, str, str]:
    """A cell's agent, task and the settings it moves from its task's defaults (lockstep) or its
    algorithm and key settings (SB3, zoo): the words REPORT.md's "Terms" define."""
    from oymb.analysis.why import agent_and_task, moved_from_defaults

    runner, task = agent_and_task(cell)
    config = cell.config
    if runner == "lockstep":
        moved = moved_from_defaults(cell)
        agent = "lockstep-sb3" if "loss=huber" in moved and "target_update=500" in moved else "lockstep"
        return agent, task, moved
    strategy = getattr(config, "her_strategy", None)
    if task.startswith("bitflip-") and strategy:
        task = f"{task}-{strategy}"
    agent = f"sb3 {config.algo}" if runner == "sb3" else f"zoo {config.zoo}"
    extra = getattr(config, "env_kwargs", None) or {}
    settings = ", ".join(f"{k}={v}" for k, v in sorted(dict(extra).items()) if k in ("continuing_task",))
    return agent, task, settings or "none"


def _cells(source: Source, root: Path) -> dict:
    from oymb.experiments.study import load_study

    return {cell.name: cell for cell in load_study(root / source.file)} if source.file else {}


def _rows(source: Source, data: Path, repository: Path) -> pd.DataFrame:
    """The comparisons of one study, in the findings' columns (standing left for later)."""
    cells = _cells(source, repository)
    frames = []
    for stem in source.tables:
        path = data / "tables" / f"{stem}.csv"
        if not path.exists() or path.stat().st_size < 5:
            continue
        table = pd.read_csv(path)
        if table.empty or "verdict" not in table.columns:
            continue
        if "cell" not in table.columns:  # the paper-scale results: one row per task
            table = table.assign(cell=table.task)
        table = table.assign(table=stem)
        frames.append(table)
    if not frames:
        return pd.DataFrame(columns=COLUMNS)
    table = pd.concat(frames, ignore_index=True)
    rows = []
    for r in table.to_dict("records"):
        cell = cells.get(r["cell"])
        if cell is not None:
            agent, task, settings = _agent(cell)
            question = signature(cell.config)
        else:  # a paper-scale task: the paper's DQN at the task's defaults
            from oymb.training.config import TrainConfig

            agent, task, settings = "lockstep", r["task"], "none"
            question = signature(TrainConfig(r["task"]).resolve())
        rows.append(
            {
                "study": source.study,
                "kind": source.kind,
                "family": r.get("family", ""),
                "hypothesis": r.get("hypothesis", r.get("family", "")),
                "cell": r["cell"],
                "task": task,
                "agent": agent,
                "settings": settings,
                "variant": r["variant"],
                "baseline": r["baseline"],
                "metric": r.get("metric") if isinstance(r.get("metric"), str) else METRIC,
                "claim": _claim(r),
                "runs": int(r["runs"]),
                "baseline_mean": r["baseline_final_mean"],
                "variant_mean": r["variant_final_mean"],
                "ratio": r["ratio"],
                "ratio_ci_low": r["ratio_ci_low"],
                "ratio_ci_high": r["ratio_ci_high"],
                "p_holm": r["p_holm"],
                "verdict": r["verdict"],
                "runs_to_settle": r.get("runs_to_settle", np.nan),
                "table": r["table"],
                "question": question,
            }
        )
    return pd.DataFrame(rows)


def _claim(row: dict) -> str:
    """``helps``, ``non-inferior`` or ``keeps-half``: the claim a comparison was judged as (a
    cell judged beside a paper claim of "at least as well" was judged as non-inferior)."""
    if str(row.get("hypothesis", "")).startswith("rule-keeps-half"):
        return "keeps-half"
    return "non-inferior" if str(row.get("claim", "")).startswith("at least as well") else "helps"


def outcome(predicted: str, verdict: str) -> str:
    """Whether ``verdict`` confirms ``predicted`` (``confirmed``), says its opposite
    (``contradicted``) or neither (``not confirmed``). "at least as well" is met by "helps" too;
    "does not help" is confirmed only by "hurts" (an inconclusive result shows no absence)."""
    if verdict == predicted or (predicted == "at least as well" and verdict == "helps"):
        return "confirmed"
    if predicted == "does not help":
        return {"hurts": "confirmed", "helps": "contradicted"}.get(verdict, "not confirmed")
    opposite = {"helps": "hurts", "hurts": "helps", "at least as well": "hurts"}[predicted]
    return "contradicted" if verdict == opposite else "not confirmed"


def _predicted(row: pd.Series) -> str:
    if row.study == "confirm-2":
        from oymb.analysis.confirm2 import PREDICTED as SECOND

        return SECOND[row.hypothesis]
    if row.claim == "non-inferior":
        return "at least as well"
    return PREDICTED.get((row.study, row.variant, row.baseline), "helps")


def findings(data: Path | str = "data", repository: Path | str = ".") -> pd.DataFrame:
    """Every study's comparisons (``sources``) with their standing (module docstring)."""
    data, repository = Path(data), Path(repository)
    studies = sources(repository)
    table = pd.concat([_rows(s, data, repository) for s in studies], ignore_index=True)
    table["key"] = [_key(r) for r in table.itertuples()]
    # a study's later table may judge a cell again on part of its runs (the exploratory study's
    # "future" family reuses its 20-run arms): that row's key names its table
    again = table.key.duplicated()
    table.loc[again, "key"] = table.key[again] + "#" + table.table[again]
    duplicated = table.key[table.key.duplicated()]
    if len(duplicated):
        raise ValueError(f"two comparisons share the key {duplicated.iloc[0]!r}")
    registered = table.kind == "confirmatory"
    table["predicted"] = ""
    table.loc[registered, "predicted"] = [_predicted(r) for _, r in table[registered].iterrows()]
    table["standing"] = ""
    table.loc[registered, "standing"] = [
        outcome(p, v) for p, v in zip(table.predicted[registered], table.verdict[registered])
    ]
    table["retested_by"] = ""
    order = {source.study: i for i, source in enumerate(studies)}
    table["order"] = table.study.map(order)
    for i, r in table[~registered].iterrows():
        same = table[
            registered
            & (table.question == r.question)
            & (table.variant == r.variant)
            & (table.baseline == r.baseline)
            & (table.metric == r.metric)
            & (table.study.map(order) > order[r.study])
        ]
        if len(same):
            latest = same.iloc[-1]
            table.loc[i, "retested_by"] = latest.key
            table.loc[i, "standing"] = retest_standing(r.verdict, latest.standing, latest.verdict)
        else:
            table.loc[i, "standing"] = "not yet retested"
    return table[COLUMNS + ["table", "question", "order"]]


def retest_standing(lead: str, outcome: str, verdict: str) -> str:
    """A lead's standing after its registered retest (``outcome`` of what the retest predicted,
    ``verdict`` its verdict): ``confirmed`` where the retest reached the lead's own verdict,
    ``contradicted`` where it reached the opposite, ``not replicated`` where it was inconclusive,
    else what the retest, testing another claim (non-inferiority), found."""
    if lead == "inconclusive":
        return f"retested: {verdict}"
    if verdict == lead:
        return "confirmed"
    if outcome == "contradicted" or {"helps": "hurts", "hurts": "helps"}.get(lead) == verdict:
        return "contradicted"
    if verdict == "inconclusive":
        return "not replicated"
    return f"retested: {verdict}"


def _key(row) -> str:
    """A comparison's key: ``study/cell:variant/baseline``, with the metric where the cell
    compares the same variants by another one (confirm-2's greedy evaluation)."""
    key = f"{row.study}/{row.cell}:{row.variant}/{row.baseline}"
    if row.metric != METRIC:
        key += f"@{row.metric}"
    return key


def number(value: float) -> str:
    """A value as every table prints it (three significant digits)."""
    return "nan" if value is None or (isinstance(value, float) and np.isnan(value)) else f"{value:.3g}"


def estimate(row) -> str:
    """ "ratio [low, high]" as the tables print it, or what stands in for a ratio that has none."""
    if np.isnan(row.ratio):
        return "no ratio (the baseline never succeeded)"
    if np.isnan(row.ratio_ci_low):
        return f"{number(row.ratio)}x (no interval: too few successes)"
    return f"{number(row.ratio)}x [{number(row.ratio_ci_low)}, {number(row.ratio_ci_high)}]"


NAMES = {
    "her": "HER",
    "oymb": "OYMB",
    "oymb-capped": "capped rule",
    "per": "PER",
    "oymb-per": "OYMB + PER",
    "oymb-goals": "OYMB, split by goal",
    "oymb-real": "real part",
    "oymb-her": "relabelled part",
    "(oymb + her) / 2": "midpoint of OYMB and HER",
}


def comparison(row) -> str:
    return f"{NAMES.get(row.variant, row.variant)} / {NAMES.get(row.baseline, row.baseline)}"


SHOWN = {
    "comparison": comparison,
    "estimate [95% CI]": estimate,
    "retested_by": lambda r: r.retested_by or "-",
}
"""The columns a rendered table derives from a findings row, by name."""


def view(rows: pd.DataFrame, *columns: str) -> pd.DataFrame:
    """``rows`` as a rendered table shows them: each of ``columns`` a findings column, or one that
    ``SHOWN`` derives from the row."""
    return pd.DataFrame(
        {c: [SHOWN[c](r) for r in rows.itertuples()] if c in SHOWN else rows[c].to_numpy() for c in columns}
    )


def answer(table: pd.DataFrame) -> pd.DataFrame:
    """REPORT's answer: every registered comparison by training successes, one per row, grouped
    by verdict (helps, at least as well, hurts, inconclusive), with the leads it retested and their
    standing (a confirmed lead is this row's)."""
    chosen = table[(table.kind == "confirmatory") & (table.metric == METRIC)]
    order = {"helps": 0, "at least as well": 1, "hurts": 2, "inconclusive": 3}
    chosen = chosen.assign(_o=chosen.verdict.map(order)).sort_values("_o", kind="stable")
    leads = table[table.retested_by != ""].groupby("retested_by").key.apply(lambda k: ", ".join(k))
    shown = view(
        chosen, "verdict", "task", "agent", "comparison", "estimate [95% CI]", "runs", "predicted", "standing"
    )
    return shown.assign(
        **{"leads it retests": [leads.get(k, "-") for k in chosen.key], "key": chosen.key.to_numpy()}
    )


def questions(table: pd.DataFrame) -> pd.DataFrame:
    """One row per question (a cell's settings, its variants and metric: ``signature``) with the
    latest registered comparison that asked it, else its latest lead."""
    ranked = table.assign(_r=table.order + (table.kind == "confirmatory") * (table.order.max() + 1))
    ranked = ranked.sort_values("_r", kind="stable")
    return (
        ranked.groupby(["question", "variant", "baseline", "metric"], sort=False).tail(1).drop(columns="_r")
    )


def open_questions(table: pd.DataFrame) -> pd.DataFrame:
    """Every open question: one whose latest registered comparison is inconclusive, or a decided
    lead (helps, hurts, at least as well) that no registered comparison has asked again; with the
    experiment that would close it (a registered comparison on fresh seeds, at the runs that give
    80% power at the observed effect where the study's table gives them)."""
    latest = questions(table[table.metric == METRIC])
    open_ = latest[
        ((latest.kind == "confirmatory") & (latest.verdict == "inconclusive"))
        | ((latest.kind != "confirmatory") & (latest.verdict != "inconclusive"))
    ]
    rows = []
    for r in open_.itertuples():
        runs = r.runs_to_settle
        known = isinstance(runs, float) and np.isfinite(runs)
        if r.kind == "confirmatory":
            why = "registered, inconclusive"
            close = (
                f"a registered retest at {int(runs)} runs (80% power at this effect)"
                if known
                else "no run count settles it at this effect"
            )
        else:
            why = f"{r.kind} lead, not yet retested"
            close = "a registered retest on fresh seeds, its runs from a power estimate on this effect"
        rows.append(
            {
                "task": r.task,
                "agent": r.agent,
                "comparison": comparison(r),
                "verdict": r.verdict,
                "estimate [95% CI]": estimate(r),
                "runs": r.runs,
                "standing": r.standing,
                "why open": why,
                "would close it": close,
                "key": r.key,
            }
        )
    return pd.DataFrame(rows)


def study_table(table: pd.DataFrame, study: str) -> pd.DataFrame:
    """One study's comparisons, for its page: estimate, verdict and standing by key."""
    return view(
        table[table.study == study],
        "cell",
        "task",
        "agent",
        "comparison",
        "runs",
        "estimate [95% CI]",
        "p_holm",
        "verdict",
        "standing",
        "retested_by",
        "key",
    )


def outcome_table(table: pd.DataFrame, study: str) -> pd.DataFrame:
    """A registered study's hypotheses: how many comparisons each made, their verdicts, and how
    many confirmed what it predicted."""
    rows = table[table.study == study]
    out = []
    for hypothesis, group in rows.groupby("hypothesis", sort=False):
        out.append(
            {
                "hypothesis": hypothesis,
                "family": group.family.iloc[0],
                **verdict_counts(group),
                "predicted": ", ".join(dict.fromkeys(group.predicted)),
                **{s: int((group.standing == s).sum()) for s in OUTCOMES},
            }
        )
    return pd.DataFrame(out)


VERDICTS = ("helps", "at least as well", "hurts", "inconclusive")
OUTCOMES = ("confirmed", "not confirmed", "contradicted")


def verdict_counts(group: pd.DataFrame) -> dict:
    """How many comparisons ``group`` holds, and how many of them reached each verdict."""
    return {"comparisons": len(group), **{v: int((group.verdict == v).sum()) for v in VERDICTS}}


def leads_table(table: pd.DataFrame) -> pd.DataFrame:
    """Every decided comparison that is not registered (a lead), one per row, with its standing."""
    rows = table[(table.kind != "confirmatory") & (table.verdict != "inconclusive")]
    return view(
        rows,
        "study",
        "kind",
        "task",
        "agent",
        "settings",
        "comparison",
        "estimate [95% CI]",
        "runs",
        "verdict",
        "standing",
        "retested_by",
        "key",
    )


def tally(table: pd.DataFrame) -> pd.DataFrame:
    """Each study's comparisons by verdict and standing, registered or not."""
    out = []
    for study, group in table.groupby("study", sort=False):
        out.append(
            {
                "study": study,
                "kind": group.kind.iloc[0],
                **verdict_counts(group),
                "retested": int((group.retested_by != "").sum())
                if group.kind.iloc[0] != "confirmatory"
                else "-",
            }
        )
    return pd.DataFrame(out)


BLOCK = re.compile(
    r"^<!-- findings:(?P<name>[\w:-]+) -->\n(?P<body>(?:(?!<!-- findings:|<!-- /findings -->).*\n)*)"
    r"<!-- /findings -->$",
    re.M,
)
"""A block of a Markdown file that ``render`` fills: the lines between ``<!-- findings:NAME -->`` and
``<!-- /findings -->``, each marker a line of its own (an empty block is two lines)."""


def block(table: pd.DataFrame, name: str) -> str:
    """The Markdown a named block holds: ``answer``, ``open``, ``study:STUDY``, ``outcome:STUDY``."""
    if name == "answer":
        return to_markdown(answer(table)).rstrip("\n")
    if name == "open":
        return to_markdown(open_questions(table)).rstrip("\n")
    if name == "leads":
        return to_markdown(leads_table(table)).rstrip("\n")
    if name == "tally":
        return to_markdown(tally(table)).rstrip("\n")
    kind, _, study = name.partition(":")
    if kind == "study":
        return to_markdown(study_table(table, study)).rstrip("\n")
    if kind == "outcome":
        return to_markdown(outcome_table(table, study)).rstrip("\n")
    raise ValueError(
        f"unknown findings block {name!r}: answer, open, leads, tally, study:STUDY or outcome:STUDY"
    )


def rendered(text: str, table: pd.DataFrame) -> str:
    """``text`` with every findings block filled from ``table``."""
    return BLOCK.sub(
        lambda m: f"<!-- findings:{m.group('name')} -->\n{block(table, m.group('name'))}\n<!-- /findings -->",
        text,
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m oymb.analysis.findings", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--root", default="data", help="the data root (default: data)")
    parser.add_argument(
        "--render",
        nargs="*",
        default=[],
        metavar="FILE",
        help="Markdown files whose findings blocks to fill from the table",
    )
    args = parser.parse_args(argv)
    table = findings(args.root)
    write_table(table, Path(args.root) / "tables" / "findings")
    for path in map(Path, args.render):
        text = path.read_text()
        new = rendered(text, table)
        if new != text:
            path.write_text(new)


if __name__ == "__main__":
    main()
