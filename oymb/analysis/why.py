"""When and why OYMB helps (docs/design.md, "When and why: the pilot"): each cell's gain, the
quantities that might order it, and how well each does, across the cells of every study.

A cell's gain is OYMB's mean final successes over HER's on its paired runs (the ratio the study
tables judge). The candidates are read from HER's arm, which a user can measure before trying
OYMB (its real-goal success rate, its minibatches' success share), and from OYMB's arm (the
extra success share it gives) and diagnostics where the cell has them (its reuse: draws per drawn
pooled tuple, per episode in lockstep and per ``diagnostics_every`` steps in Stable-Baselines3, so
not comparable across runners; the same per update, which is the draws per pooled tuple per update
where a period draws every pooled tuple and is at least 1 / its updates where it does not, so it
compares across runners only above that floor; its over-estimation against HER's, lockstep only).
How well each orders the gains is Spearman's rank correlation (``scipy.stats.spearmanr``) over the
cells that have it.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from oymb.analysis.confirm_report import finals as run_finals
from oymb.analysis.confirm_report import hypothesis_table
from oymb.analysis.stats import ALPHA, CONFIDENCE, RESAMPLES
from oymb.core.variants import VARIANTS
from oymb.envs.tasks import PAPER_TASKS, TASKS
from oymb.experiments.result_files import read_diagnostics, read_verified_csv
from oymb.experiments.study import Cell, Hypothesis, arm_variant, cell_paths, load_study
from oymb.training.config import TrainConfig

PREDICTORS = {
    "her_success_rate": "HER's real-goal successes per episode",
    "her_batch_share": "HER's share of successful tuples in a minibatch",
    "extra_share": "OYMB's share of successful tuples in a minibatch minus HER's",
    "reuse_per_update": "OYMB's draws per drawn pooled tuple per update (the larger of its pools' means)",
    "overestimation": "OYMB's mean Q(s0) - discounted return, minus HER's",
}
"""The quantities that might order a cell's gain (``cell_facts`` reads each), in the words of the
figure's axes. ``cell_facts`` also gives the reuse per diagnostics period, which is not among them:
its period is an episode in lockstep and ``diagnostics_every`` steps in Stable-Baselines3, so it
ranks cells by runner."""

BATCH_SHARE = ("nonzero_fraction", "batch_success")
"""The successful share of a minibatch: the lockstep runner's column, then Stable-Baselines3's."""


UPDATES = ("updates", "samples")
"""The updates of a diagnostics period: the lockstep runner's column (an episode's), then
Stable-Baselines3's (``diagnostics_every`` steps')."""


def _share(frame: pd.DataFrame) -> float:
    column = next((c for c in BATCH_SHARE if c in frame.columns), None)
    return float(frame[column].mean()) if column else np.nan


def cell_facts(frame: pd.DataFrame, diagnostics: pd.DataFrame | None = None,
               variant: str = "oymb", baseline: str = "her") -> dict:
    """One cell's gain and candidates, from its rows (and its diagnostics, where it has them)."""
    paired = run_finals(frame)[[baseline, variant]].dropna()
    runs = paired.index
    base, treated = paired[baseline].to_numpy(float), paired[variant].to_numpy(float)
    her, oymb = frame[frame.variant == baseline], frame[frame.variant == variant]
    facts = {
        "runs": len(runs),
        "her_final_mean": base.mean(),
        "oymb_final_mean": treated.mean(),
        "gain": treated.mean() / base.mean() if base.mean() > 0 else np.nan,
        "her_success_rate": float(her.success.mean()),
        "her_batch_share": _share(her),
        "extra_share": _share(oymb) - _share(her),
        "reuse": np.nan,
        "reuse_per_update": np.nan,
        "overestimation": np.nan,
    }
    if diagnostics is not None and len(diagnostics):
        mine = diagnostics[diagnostics.variant == variant]
        reuse = mine[["real_reuse_mean", "relabelled_reuse_mean"]].max(axis=1)
        facts["reuse"] = float(reuse.mean()) if reuse.notna().any() else np.nan
        updates = next((mine[c] for c in UPDATES if c in mine.columns), None)
        if updates is not None:
            per_update = reuse / updates.where(updates > 0)
            facts["reuse_per_update"] = float(per_update.mean()) if per_update.notna().any() else np.nan
        if "q_start" in diagnostics.columns:
            gap = (diagnostics.q_start - diagnostics.discounted_return).groupby(diagnostics.variant).mean()
            facts["overestimation"] = float(gap.get(variant, np.nan) - gap.get(baseline, np.nan))
    return facts


def gain_table(cells: dict[tuple[str, str], tuple[pd.DataFrame, pd.DataFrame | None]],
               variant: str = "oymb", baseline: str = "her",
               runners: dict[tuple[str, str], str] | None = None) -> pd.DataFrame:
    """``cell_facts`` of every (study, cell) that has both arms, one row each, with the runner that
    trained it (``runners``, from each cell's config: ``every_runner``; "lockstep" where not given)."""
    rows = []
    for (study, cell), (frame, diagnostics) in cells.items():
        if {variant, baseline} <= set(frame.variant.unique()):
            runner = (runners or {}).get((study, cell), "lockstep")
            rows.append({"study": study, "cell": cell, "runner": runner,
                         **cell_facts(frame, diagnostics, variant, baseline)})
    columns = ["study", "cell", "runner", "runs", "her_final_mean", "oymb_final_mean", "gain", *PREDICTORS,
               "reuse"]
    return pd.DataFrame(rows, columns=columns)


def ordering(table: pd.DataFrame) -> pd.DataFrame:
    """For each candidate: over the cells with a gain (0 included: OYMB never succeeded where HER
    did) and a value, Spearman's rho between the candidate and the gain, its p-value and the
    number of cells; best first. Cells where HER never succeeded have no gain and are left out."""
    rows = []
    for name, meaning in PREDICTORS.items():
        known = table[np.isfinite(table.gain) & np.isfinite(table[name])]
        ranked = len(known) >= 3 and known[name].nunique() > 1 and known.gain.nunique() > 1
        rho, p = stats.spearmanr(known[name], known.gain) if ranked else (np.nan, np.nan)
        rows.append({"predictor": name, "meaning": meaning, "cells": len(known),
                     "spearman_rho": float(rho), "p_value": float(p)})
    found = pd.DataFrame(rows)
    return found.sort_values("spearman_rho", key=np.abs, ascending=False, na_position="last",
                             kind="stable").reset_index(drop=True)


def ordering_by_runner(table: pd.DataFrame) -> pd.DataFrame:
    """``ordering`` within each runner's cells (``gain_table``'s ``runner``), lockstep first: a
    candidate may order one runner's gains and not the other's, or rank the two runners apart."""
    parts = [ordering(table[table.runner == runner]).assign(runner=runner)
             for runner in sorted(table.runner.unique())]
    columns = ["runner", "predictor", "meaning", "cells", "spearman_rho", "p_value"]
    return pd.concat(parts, ignore_index=True)[columns] if parts else pd.DataFrame(columns=columns)


def pilot_table(cells: dict[str, tuple[pd.DataFrame, pd.DataFrame | None]], jobs: dict[str, list[dict]],
                rate: float = 0.0) -> pd.DataFrame:
    """The pilot's question per cell and variant: did it learn something, and what does a run
    cost? Runs; mean final training successes; runs with any training success; the mean of each
    run's last greedy evaluation success (NaN without evaluation); job-seconds per run (``jobs``:
    each cell's JSON ``jobs`` records, a job's wall time spread over the runs it trained)."""
    rows = []
    for name, (frame, diagnostics) in cells.items():
        finals = run_finals(frame)
        known = {*VARIANTS, *frame.variant.unique()}
        for variant in frame.variant.unique():
            mine = finals[variant].dropna()
            times = [j["wall_time_s"] for j in jobs.get(name, []) if arm_variant(j["arm"], known) == variant]
            rows.append({"cell": name, "variant": variant, "runs": len(mine),
                         "final_mean": float(mine.mean()), "runs_learning": int((mine > rate).sum()),
                         "last_eval_success": last_evaluation(diagnostics, variant),
                         "seconds_per_run": sum(times) / len(mine) if times else np.nan})
    return pd.DataFrame(rows)


STUDIES = {
    "confirm": ("studies/confirm.toml", "confirm"),
    "fidelity": ("studies/fidelity.toml", "fidelity"),
    "beyond": ("studies/beyond.toml", "study"),
    "sb3": ("studies/sb3.toml", "study-sb3"),
    "why": ("studies/why.toml", "why"),
}
"""Every study whose cells compare OYMB with HER by final successes: its file, and its folder under
the data root (the paper-scale results are read from ``results/`` beside them). The zoo's cells
are judged by steps to a success rate, not by successes, and are left out."""


Cells = dict[str, tuple[pd.DataFrame, pd.DataFrame | None]]
"""A study's cells by name: each one's rows and its diagnostics (None where it has none)."""


def study_cells(study_file: Path | str, out: Path | str) -> Cells:
    """The rows and diagnostics of every cell of ``study_file`` that ``out`` holds (a study's
    notebook may train only some of them), each checked against its JSON."""
    found = {}
    for cell in load_study(study_file):
        csv, meta = cell_paths(Path(out), cell)
        if meta.exists():
            found[cell.name] = (read_verified_csv(csv, meta), read_diagnostics(csv, meta))
    return found


def every_cell(root: Path | str, repository: Path | str = ".",
               studies: dict[str, tuple[str, str]] = STUDIES) -> dict[tuple[str, str], tuple]:
    """Every committed cell, keyed (study, cell): the paper-scale tasks
    (``paper``) and the cells of ``studies`` (each a study file under ``repository`` and a folder
    under ``root``, or an absolute one)."""
    root, repository = Path(root), Path(repository)
    cells = {}
    for task in PAPER_TASKS:
        csv, meta = root / "results" / f"{task}.csv.gz", root / "results" / f"{task}.json"
        if meta.exists():
            cells[("paper", task)] = (read_verified_csv(csv, meta), read_diagnostics(csv, meta))
    for study, (path, folder) in studies.items():
        if (repository / path).exists() and (root / folder).exists():
            for name, found in study_cells(repository / path, root / folder).items():
                cells[(study, name)] = found
    return cells


def every_runner(root: Path | str, repository: Path | str = ".",
                 studies: dict[str, tuple[str, str]] = STUDIES) -> dict[tuple[str, str], str]:
    """The runner of each cell ``every_cell`` finds, as its study file's config gives it (the
    paper-scale tasks are lockstep)."""
    root, repository = Path(root), Path(repository)
    found = {("paper", task): "lockstep" for task in PAPER_TASKS
             if (root / "results" / f"{task}.json").exists()}
    for study, (path, folder) in studies.items():
        if (repository / path).exists() and (root / folder).exists():
            found |= {(study, cell.name): cell.runner for cell in load_study(repository / path)
                      if cell_paths(root / folder, cell)[1].exists()}
    return found


def last_evaluation(diagnostics: pd.DataFrame | None, variant: str) -> float:
    """The mean over runs of each run's last greedy evaluation success (NaN without evaluation)."""
    if diagnostics is None or "eval_success" not in diagnostics.columns:
        return np.nan
    evaluated = diagnostics[(diagnostics.variant == variant) & diagnostics.eval_success.notna()]
    return float(evaluated.groupby("run").eval_success.last().mean()) if len(evaluated) else np.nan


def why_table(cells: Cells, hypotheses: list[Hypothesis]) -> pd.DataFrame:
    """The study's comparisons judged by family (``confirm_report.hypothesis_table``, the one
    decision rule), each beside what might explain it: both arms' last greedy evaluation success,
    OYMB's extra batch share, its reuse and over-estimation (``cell_facts``), and the standardised
    paired effect d (``oymb.analysis.power.effect``) a next study's run count is planned from."""
    from oymb.analysis.power import effect

    table = hypothesis_table({name: frame for name, (frame, _) in cells.items()}, hypotheses,
                             {name: diagnostics for name, (_, diagnostics) in cells.items()})
    extra = []
    for row in table.itertuples():
        frame, diagnostics = cells[row.cell]
        facts = cell_facts(frame, diagnostics, row.variant, row.baseline)
        both = run_finals(frame)[[row.variant, row.baseline]].dropna()
        spread = (both[row.variant] - both[row.baseline]).std(ddof=1)
        extra.append({
            "baseline_eval": last_evaluation(diagnostics, row.baseline),
            "variant_eval": last_evaluation(diagnostics, row.variant),
            **{k: facts[k] for k in ("extra_share", "reuse_per_update", "overestimation")},
            "effect_d": effect(both[row.variant], both[row.baseline]) if spread > 0 else np.nan,
        })
    return pd.concat([table, pd.DataFrame(extra, index=table.index)], axis=1)


def cost_table(study_file: Path | str, out: Path | str, hypotheses: list[Hypothesis]) -> pd.DataFrame:
    """Job-hours per family of ``study_file`` from its cells' JSON (a job counted once, in the first
    family naming a cell it trained for: HER's arm of a cell is shared by the cells whose HER
    settings agree), with its cells, runs and jobs."""
    cells = {cell.name: cell for cell in load_study(study_file)}
    seen, rows = set(), []
    for family in dict.fromkeys(h.family for h in hypotheses):
        names = list(dict.fromkeys(n for h in hypotheses if h.family == family for n in h.cells))
        seconds, jobs = 0.0, 0
        for name in names:
            for job in json.loads(cell_paths(Path(out), cells[name])[1].read_text())["jobs"]:
                key = (job["arm"], job["job"])
                if key not in seen:
                    seen.add(key)
                    seconds += job["wall_time_s"]
                    jobs += 1
        rows.append({"family": family, "cells": len(names),
                     "paired_runs": sum(cells[n].config.runs for n in names), "jobs": jobs,
                     "job_hours": seconds / 3600})
    table = pd.DataFrame(rows)
    total = {"family": "all", "cells": len(cells), "paired_runs": int(table.paired_runs.sum()),
             "jobs": int(table.jobs.sum()), "job_hours": float(table.job_hours.sum())}
    return pd.concat([table, pd.DataFrame([total])], ignore_index=True)


def leads(table: pd.DataFrame, tests: int, target: float = 0.8,
          runs: tuple[int, ...] = (12, 20, 30)) -> pd.DataFrame:
    """Every comparison of ``table`` (``why_table``) that is not inconclusive or whose interval
    excludes 1, as a hypothesis for a next confirmatory study: its ratio and effect d, the paired
    runs for ``target`` power in a Holm family of ``tests`` (its first step, alpha 0.05 / tests), and
    the power at each of ``runs``: a paired t-test's, by the noncentral t (``oymb.analysis.power``).
    The d is this study's own, measured on the runs that made the comparison a lead, so it tends to
    overstate the effect a next study meets: its run counts are a floor."""
    from oymb.analysis.power import power, runs_for

    alpha = ALPHA / tests
    planned = [f"runs_for_{target:.0%}_power", *(f"power_at_{n}" for n in runs)]
    found = table[(table.verdict != "inconclusive") | (table.ratio_ci_low > 1) | (table.ratio_ci_high < 1)]
    rows = []
    for row in found.itertuples():
        d = row.effect_d
        rows.append({"family": row.family, "cell": row.cell, "variant": row.variant,
                     "baseline": row.baseline, "ratio": row.ratio, "ratio_ci_low": row.ratio_ci_low,
                     "ratio_ci_high": row.ratio_ci_high, "verdict": row.verdict, "effect_d": d,
                     planned[0]: runs_for(d, alpha, target, exact=True) if np.isfinite(d) and d else np.nan,
                     **{name: power(d, n, alpha, exact=True) if np.isfinite(d) else np.nan
                        for name, n in zip(planned[1:], runs)}})
    return pd.DataFrame(rows, columns=[*LEAD_COLUMNS, *planned])


LEAD_COLUMNS = ["family", "cell", "variant", "baseline", "ratio", "ratio_ci_low", "ratio_ci_high", "verdict",
                "effect_d"]
"""The leads table's columns before its planned runs and power (a table with no row keeps them all)."""


def agent_and_task(cell: Cell) -> tuple[str, str]:
    """Which agent a cell trains (``lockstep``: the lockstep trainer, at the settings its ``moved``
    column names; ``sb3``: Stable-Baselines3's DQN) and on which task, by the lockstep task's name
    in both (an SB3 env that is a task's base is named as that task: ``bitflip-12``,
    ``robo-medium``), so that one task reads the same under both agents."""
    config = cell.config
    if cell.runner == "lockstep":
        return "lockstep", config.task
    bits = dict(config.env_kwargs or {}).get("n_bits")
    if config.env == "BitFlippingEnv" and bits:
        return cell.runner, f"bitflip-{bits}"
    named = [task.name for task in TASKS.values() if task.env_id == config.env]
    return cell.runner, named[0] if named else config.env


def moved_from_defaults(cell: Cell) -> str:
    """A lockstep cell's settings that differ from its task's defaults (``settings_moved``
    against the task at its defaults); ``(SB3 runner)`` for a cell of another runner, whose settings
    are its own (``algo_kwargs``)."""
    if cell.runner != "lockstep":
        return "(SB3 runner)"
    default = Cell(cell.name, TrainConfig(cell.config.task, variants=cell.config.variants).resolve())
    return settings_moved(cell, default)


def settings_moved(cell: Cell, base: Cell) -> str:
    """The settings ``cell`` gives otherwise than ``base`` (neither its runs nor its seed), as
    ``key=value`` joined by ``, ``; ``none`` when it has the same."""
    mine, theirs = cell.config.read_settings(), base.config.read_settings()
    moved = [f"{k}={_text(mine[k])}" for k in mine if k not in UNMOVED and mine[k] != theirs.get(k)]
    return ", ".join(moved) or "none"


UNMOVED = ("runs", "seed", "first_run", "variants", "eval_every", "eval_episodes")
"""Settings that decide no run's training (how many, from which seed, what is evaluated)."""


def _text(value) -> str:
    return "x".join(map(str, value)) if isinstance(value, (list, tuple)) else str(value)


def family_rows(table: pd.DataFrame, design: list[Cell], family: str,
                base: str | None = None) -> pd.DataFrame:
    """The rows of ``table`` (``why_table``) in ``family``, each with its cell's agent and task and
    the settings its cell moves: from the ``base`` cell where one is named, else (lockstep cells)
    from its task's defaults."""
    cells = {cell.name: cell for cell in design}
    rows = table[table.family == family].copy()
    described = [agent_and_task(cells[name]) for name in rows.cell]
    rows.insert(1, "agent", [a for a, _ in described])
    rows.insert(2, "task", [t for _, t in described])
    moved = [moved_from_defaults(cells[name]) if base is None else settings_moved(cells[name], cells[base])
             for name in rows.cell]
    rows.insert(3, "moved", moved)
    return rows.reset_index(drop=True)


def ratio_of_ratios(first: pd.DataFrame, second: pd.DataFrame, seed: int = 0) -> tuple[float, float, float]:
    """How many times the first ratio is the second: ``first`` and ``second`` each a (variant,
    baseline) pair of paired final successes (columns in that order, indexed by run), the ratio of
    their ratios on the runs both have, with a 95% BCa interval that resamples those runs together
    (``scipy.stats.bootstrap`` over run positions): a study's cells share seeds by run number, and
    two comparisons may share an arm (MountainCar's HER), so the two are not independent.
    Descriptive: the studies' decision rule judges each ratio alone, not their contrast. NaN where
    fewer than 2 runs are shared or either ratio is undefined (a mean of 0 below it or, for the
    second, above it)."""
    common = first.index.intersection(second.index)
    a, b = first.loc[common].to_numpy(float).T, second.loc[common].to_numpy(float).T
    if len(common) < 2 or a[1].mean() <= 0 or b[1].mean() <= 0 or b[0].mean() <= 0:
        return np.nan, np.nan, np.nan

    def contrast(i, axis=-1):
        i = i.astype(np.int64)
        with np.errstate(divide="ignore", invalid="ignore"):
            return (a[0][i].mean(axis) / a[1][i].mean(axis)) / (b[0][i].mean(axis) / b[1][i].mean(axis))

    value = float(contrast(np.arange(len(common))))
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a degenerate resample gives NaN bounds, handled below
        found = stats.bootstrap((np.arange(len(common), dtype=float),), contrast, vectorized=True,
                                method="BCa", n_resamples=RESAMPLES, confidence_level=CONFIDENCE,
                                random_state=seed).confidence_interval
    low, high = float(found.low), float(found.high)
    return (value, low, high) if np.isfinite([low, high]).all() else (value, np.nan, np.nan)


CONTRAST_COLUMNS = ["against", "ratio_over_it", "ratio_over_it_low", "ratio_over_it_high"]


def against(rows: pd.DataFrame, cells: Cells, reference: str, variant: str = "oymb") -> pd.DataFrame:
    """``rows`` (``family_rows``) with each comparison's ratio over ``reference``'s (``variant``
    against the row's baseline in that cell; ``ratio_of_ratios``): does OYMB's effect there
    differ from its effect in the reference cell? The reference's own row has none."""
    if reference not in cells:
        raise ValueError(f"unknown reference cell {reference!r}; expected one of {', '.join(cells)}")
    found = []
    for row in rows.itertuples():
        mine = run_finals(cells[row.cell][0])[[row.variant, row.baseline]].dropna()
        theirs = run_finals(cells[reference][0])[[variant, row.baseline]].dropna()
        own = row.cell == reference and row.variant == variant
        found.append([reference, *((np.nan,) * 3 if own else ratio_of_ratios(mine, theirs))])
    return pd.concat([rows, pd.DataFrame(found, columns=CONTRAST_COLUMNS, index=rows.index)], axis=1)


FAMILY_COLUMNS = ["cell", "agent", "task", "moved", "variant", "baseline", "runs", "baseline_final_mean",
                  "variant_final_mean", "ratio", "ratio_ci_low", "ratio_ci_high", "p_holm", "verdict",
                  "baseline_eval", "variant_eval", "extra_share", "reuse_per_update", "overestimation",
                  "ratio_over_it", "ratio_over_it_low", "ratio_over_it_high"]
"""What a family's table shows (``why_table`` holds every column, the p-values and effects included)."""


def family_table(table: pd.DataFrame, design: list[Cell], cells: Cells, family: str, reference: str,
                 base: str | None = None) -> pd.DataFrame:
    """A family's rows as the report shows them: ``family_rows`` (settings moved from ``base``, or
    from the task's defaults) with each ratio over ``reference``'s (``against``), in
    ``FAMILY_COLUMNS``."""
    return against(family_rows(table, design, family, base), cells, reference)[FAMILY_COLUMNS]
