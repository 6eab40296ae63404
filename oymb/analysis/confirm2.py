"""The second confirmatory study (``studies/confirm-2.toml``; docs/design.md, "Second confirmatory
study"): how it got its run counts and what became of each lead.

Its plan (``plan_table``, ``cost_table``): each of its comparisons beside the earlier cell it was
planned from, that cell's standardised effect for the comparison's claim, the power at the runs the
file gives it and the runs 80% would need, by the paired t-test (``oymb.analysis.power``): at Holm's
first step in its family (alpha 0.05 / the family's tests), but for a claim of non-inferiority,
which the decision rule grants on the 95% interval's lower bound alone (alpha 0.05).
``python -m oymb.analysis.confirm2`` prints both tables.

The effect is the mean over the standard deviation of each earlier pair's difference for the
claim: variant - baseline ("helps", "hurts"), variant - 0.9 x baseline ("non-inferior": the ratio's
lower bound must reach the margin), variant - (box + baseline) / 2 ("keeps-half"); for steps to
a greedy success rate, fewer being better, the baseline's steps less the variant's (times 0.9 for
"non-inferior"). Where no earlier cell ran the rule (BitFlipping at 8, 10 and 18 bits,
FetchReach), the box stands in for it (``proxy``): the rule is the box wherever HER's own share
of successes is at least half of lambda, and HER's mean batch share in those BitFlipping cells
is 0.119 to 0.403 against half of lambda's 0.125 (``confirm_batches``), so the cap binds little
there but early in a run.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from oymb.analysis.confirm_report import run_values
from oymb.analysis.power import power, runs_for
from oymb.analysis.stats import MARGIN
from oymb.analysis.why import study_cells
from oymb.experiments.study import load_hypotheses, load_study

STUDY = "studies/confirm-2.toml"
SOURCES = {"confirm": ("studies/confirm.toml", "data/confirm"), "why": ("studies/why.toml", "data/why"),
           "why-rule": ("studies/why-rule.toml", "data/why-rule"), "zoo": ("studies/zoo.toml", "data/zoo")}
"""The earlier studies a count is planned from: study file and committed folder."""


@dataclass(frozen=True)
class Source:
    """The earlier cell a comparison is planned from, and which of its variants plays each arm."""

    study: str
    cell: str
    arms: tuple[str, ...]
    proxy: bool = False
    scale: float = 1.0
    """The new cell's step budget over the earlier one's (its cost is taken as proportional)."""


PLANNED: dict[str, Source] = {
    # the rule against HER (non-inferior) and the half of the box's gain it keeps
    **{f"K-bitflip-{n}-{s}": Source("why-rule", f"C-bitflip-{n}-{s}", ("oymb-capped", "oymb", "her"))
       for n in (12, 15) for s in ("final", "future")},
    **{f"K-bitflip-{n}-{s}": Source("confirm", f"N-bitflip-{n}-{s}", ("oymb", "oymb", "her"), proxy=True)
       for n in (8, 10, 18) for s in ("final", "future") if (n, s) != (18, "final")},
    **{f"K-{t}": Source("why-rule", f"C-{t}", ("oymb-capped", "oymb", "her"))
       for t in ("mountaincar", "robo-medium", "robo-hard", "robo-multi", "lunarlander-gentle")},
    "K-fetchreach-tqc": Source("zoo", "X-fetchreach-tqc-oymb", ("oymb", "oymb", "her"), proxy=True,
                               scale=0.5),
    # the why-study's leads, and its prediction on a setting it did not run
    "L-robo-medium": Source("why", "X-lockstep-robo", ("oymb", "oymb", "her")),
    **{f"L-mountaincar-{part}": Source("why", "M-mountaincar", ("oymb", "oymb", "her"))
       for part in ("box", "real", "relabelled")},
    "L-mountaincar-2-tuples": Source("why", "M-mountaincar-2-tuples", ("oymb", "oymb", "her")),
    "P-lockstep-sb3-bitflip-10": Source("why", "X-lockstep-sb3-bitflip", ("oymb", "oymb", "her")),
}
"""Each confirm-2 cell's earlier cell: (rule, box, baseline) variants there (the box standing in
for the rule where ``proxy``)."""


PREDICTED = {"rule-no-harm": "at least as well", "rule-keeps-half": "helps", "lead-sb3-bitflip": "helps",
             "lead-lockstep-robo": "helps", "lead-mountaincar-box": "hurts", "lead-mountaincar-real": "hurts",
             "lead-mountaincar-relabelled": "hurts", "lead-mountaincar-dose": "hurts",
             "prediction-lockstep-bitflip": "hurts", "fetchreach-rule": "at least as well",
             "secondary-greedy": "at least as well"}
"""The verdict each hypothesis predicts: its earlier verdict, or for a claim of non-inferiority "at
least as well" ("helps" meets it too; a keeps-half "helps" is more than half the gain kept)."""


def outcome(hypothesis: str, verdict: str) -> str:
    """Whether a comparison's verdict confirms what its hypothesis predicted ("confirmed"), says
    the opposite ("contradicted") or neither ("not confirmed")."""
    predicted = PREDICTED[hypothesis]
    if verdict == predicted or (predicted == "at least as well" and verdict == "helps"):
        return "confirmed"
    opposite = {"helps": "hurts", "hurts": "helps", "at least as well": "hurts"}[predicted]
    return "contradicted" if verdict == opposite else "not confirmed"


def leads_table(verdicts: pd.DataFrame) -> pd.DataFrame:
    """The verdicts (``confirm_report.hypothesis_table``) beside each hypothesis's prediction, the
    earlier cell it was planned from and whether it is confirmed."""
    table = verdicts[["hypothesis", "family", "cell", "variant", "baseline", "ratio", "ratio_ci_low",
                      "ratio_ci_high", "p_holm", "verdict"]].copy()
    table.insert(4, "planned_from", [f"{PLANNED[c].study}/{PLANNED[c].cell}" for c in table.cell])
    table["predicted"] = table.hypothesis.map(PREDICTED)
    table["outcome"] = [outcome(h, v) for h, v in zip(table.hypothesis, table.verdict)]
    return table


def differences(values: pd.DataFrame, claim: str, metric: str, arms: tuple[str, ...],
                variant: str, baseline: str) -> np.ndarray:
    """Each earlier pair's difference for ``claim`` (module docstring)."""
    rule, box, her = arms
    as_arm = {"oymb-capped": rule, "oymb": box, "her": her}
    both = values.dropna()
    v = both[as_arm.get(variant, variant)].to_numpy(float)
    if claim == "keeps-half":
        return v - (both[box].to_numpy(float) + both[her].to_numpy(float)) / 2
    b = both[as_arm.get(baseline, baseline)].to_numpy(float)
    if metric == "steps_to_eval_success":
        v, b = b, v  # fewer steps is better: the baseline's steps play the variant's part
    return v - (MARGIN if claim == "non-inferior" else 1.0) * b


def planned(d_values: np.ndarray, runs: int, alpha: float, claim: str) -> dict:
    """The effect d of earlier differences, the power at ``runs`` and the runs for 80%. A claim
    of non-inferiority or of half the gain holds only in its own direction: there a d at or
    below 0 has no power. Differences without spread (two arms alike run for run) settle at
    any count. Without earlier pairs (a cell that never evaluated) all is NaN."""
    if len(d_values) < 2:
        return {"effect_d": np.nan, "runs": runs, "power": np.nan, "runs_for_80%": np.nan}
    spread = d_values.std(ddof=1)
    if spread == 0:
        d = np.inf if d_values.mean() > 0 else np.nan
        return {"effect_d": d, "runs": runs, "power": 1.0 if d == np.inf else 0.0,
                "runs_for_80%": 2 if d == np.inf else np.nan}
    d = float(d_values.mean() / spread)
    if claim in ("non-inferior", "keeps-half") and d <= 0:
        return {"effect_d": d, "runs": runs, "power": 0.0, "runs_for_80%": np.inf}
    return {"effect_d": d, "runs": runs, "power": power(d, runs, alpha, exact=True),
            "runs_for_80%": runs_for(d, alpha, exact=True)}


def plan_table(study: str = STUDY, root: Path | str = ".") -> pd.DataFrame:
    """One row per comparison of ``study``: its family, cell, claim and metric, the earlier cell
    and its runs, the effect d, the runs the file gives, the power there and the runs for 80%."""
    root = Path(root)
    runs = {cell.name: cell.config.runs for cell in load_study(root / study)}
    hypotheses = load_hypotheses(root / study)
    tests = pd.Series([h.family for h in hypotheses for _ in h.cells for _ in h.compare]).value_counts()
    loaded: dict[str, dict] = {}
    rows = []
    for h in hypotheses:
        # "at least as well" needs only the interval's lower bound at the margin, as decide judges
        # it: the 95% interval's level; every other verdict needs the Holm-adjusted p
        alpha = 0.05 if h.claim == "non-inferior" else 0.05 / tests[h.family]
        for name in h.cells:
            source = PLANNED[name]
            if source.study not in loaded:
                loaded[source.study] = study_cells(*(root / p for p in SOURCES[source.study]))
            frame, diagnostics = loaded[source.study][source.cell]
            try:
                values = run_values(frame, diagnostics, h.metric)
            except ValueError:  # the earlier cell did not evaluate: this comparison has no plan
                values = None
            for arms in h.compare:
                d_values = (np.array([]) if values is None else
                            differences(values, h.claim, h.metric, source.arms, arms[0], arms[-1]))
                rows.append({"family": h.family, "cell": name, "compare": " vs ".join(arms), "claim": h.claim,
                             "metric": h.metric, "planned_from": f"{source.study}/{source.cell}",
                             "proxy": source.proxy, "earlier_runs": len(d_values),
                             **planned(d_values, runs[name], alpha, h.claim)})
    return pd.DataFrame(rows)


def cost_table(study: str = STUDY, root: Path | str = ".", chunk_runs: int = 20) -> pd.DataFrame:
    """The study's job-hours before it runs: each arm it trains (an arm two cells share trains
    once, ``oymb.experiments.study.plan``) at its runs times the job-seconds per run its earlier
    cell's arm took (the rule's arm, or the box where the rule stands in), with a total row."""
    from oymb.experiments.study import arm_name, arm_variant, cell_paths, plan

    root = Path(root)
    cells = load_study(root / study)
    owner = {arm_name(arm): (cell, arm.variants[0]) for cell in cells for arm in cell.arms}
    seconds: dict[tuple[str, str], float] = {}
    rows = []
    for name, jobs in plan(cells, chunk_runs).items():
        cell, variant = owner[name]
        source = PLANNED[cell.name]
        as_arm = dict(zip(("oymb-capped", "oymb", "her"), source.arms)).get(variant, variant)
        key = (source.study, source.cell)
        if key not in seconds:
            earlier = {c.name: c for c in load_study(root / SOURCES[source.study][0])}[source.cell]
            record = json.loads(cell_paths(root / SOURCES[source.study][1], earlier)[1].read_text())
            for v in earlier.config.variants:
                took = sum(j["wall_time_s"] for j in record["jobs"]
                           if arm_variant(j["arm"], earlier.config.variants) == v)
                seconds[key + (v,)] = took / earlier.config.runs
        runs = sum(job.config.runs for job in jobs)
        rows.append({"cell": cell.name, "variant": variant, "runs": runs, "jobs": len(jobs),
                     "job_hours": runs * seconds[key + (as_arm,)] * source.scale / 3600})
    table = pd.DataFrame(rows)
    return pd.concat([table, pd.DataFrame([{"cell": "all", "variant": "", "runs": int(table.runs.sum()),
                                            "jobs": int(table.jobs.sum()),
                                            "job_hours": float(table.job_hours.sum())}])], ignore_index=True)


if __name__ == "__main__":
    pd.set_option("display.width", 250)
    print(plan_table(*sys.argv[1:]).to_string(index=False, float_format=lambda x: f"{x:.3g}"))
    print(cost_table(*sys.argv[1:]).to_string(index=False, float_format=lambda x: f"{x:.3g}"))
