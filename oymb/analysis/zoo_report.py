"""The zoo cells' tables (REPORT.md, "rl-baselines3-zoo"): greedy evaluation against steps, and
each run beside the zoo's own benchmark.

A zoo cell's rows hold its training episodes (``phase == "train"``) and the zoo's evaluations
(``phase == "eval"``: the share of the evaluation's greedy episodes that succeeded and their mean
return, every ``eval_freq`` steps).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

BENCHMARK = {("tqc", "FetchReach-v4"): (-1.659, 0.873)}
"""rl-baselines3-zoo's ``benchmark.md`` (one trained agent per row, evaluated on 3,000 episodes):
mean and standard deviation of its episode reward, for the entry each id maps to
(``FetchReach-v1``). The zoo has no SAC FetchReach row."""
RATE = 0.9
"""The evaluation success rate a run must reach."""


def steps_to(rate: float) -> str:
    """The column of the steps until the evaluation success rate first reached ``rate``."""
    return f"steps_to_{rate * 100:g}pct"


def evaluations(frame: pd.DataFrame) -> pd.DataFrame:
    return frame[frame.phase == "eval"].sort_values(["variant", "run", "timesteps"], kind="stable")


def runs_table(cells: dict[str, pd.DataFrame], study: list, rate: float = RATE) -> pd.DataFrame:
    """One row per cell, variant and run: the steps of its first evaluation whose success rate
    reached ``rate`` (NaN: none within the budget), its last evaluation's success rate and mean
    return, its training successes, and whether the last return lies within one standard
    deviation of the zoo's benchmark (NaN where the zoo has none). ``study`` is the cells as
    ``oymb.experiments.study.load_study`` reads them."""
    configs = {cell.name: cell.config for cell in study}
    rows = []
    for name, frame in cells.items():
        benchmark = BENCHMARK.get((configs[name].zoo, configs[name].env))
        trained = frame[frame.phase == "train"]
        for (variant, run), part in evaluations(frame).groupby(["variant", "run"], sort=False):
            reached = part.timesteps[part.eval_success >= rate]
            last = part.iloc[-1]
            mine = trained[(trained.variant == variant) & (trained.run == run)]
            within = (np.nan if benchmark is None else
                      float(abs(last.eval_return - benchmark[0]) <= benchmark[1]))
            rows.append({"cell": name, "variant": variant, "run": int(run), "seed": int(last.seed),
                         steps_to(rate): float(reached.iloc[0]) if len(reached) else np.nan,
                         "final_eval_success": float(last.eval_success),
                         "final_eval_return": float(last.eval_return),
                         "train_successes": int(mine.success.sum()),
                         "within_benchmark": within})
    return pd.DataFrame(rows)


def summary_table(runs: pd.DataFrame, study: list, rate: float = RATE) -> pd.DataFrame:
    """Per cell and variant: runs, how many reached ``rate`` within the budget, the median steps
    of those that did, the mean final evaluation return over runs and the zoo's benchmark."""
    configs = {cell.name: cell.config for cell in study}
    steps = steps_to(rate)
    rows = []
    for (name, variant), part in runs.groupby(["cell", "variant"], sort=False):
        config = configs[name]
        benchmark = BENCHMARK.get((config.zoo, config.env), (np.nan, np.nan))
        rows.append({"cell": name, "zoo": config.zoo, "variant": variant, "runs": len(part),
                     f"reached_{rate * 100:g}pct": int(part[steps].notna().sum()),
                     f"median_{steps}": float(part[steps].median()),
                     "final_eval_success": float(part.final_eval_success.mean()),
                     "final_eval_return": float(part.final_eval_return.mean()),
                     "benchmark_return": benchmark[0], "benchmark_sd": benchmark[1]})
    return pd.DataFrame(rows)


def comparison_table(runs: pd.DataFrame, baseline: str = "her", rate: float = RATE) -> pd.DataFrame:
    """Each cell holding OYMB and HER on the same seeds: OYMB against HER by training successes
    within the budget (the ratio with its paired BCa interval, the paired permutation test and
    the probability of improvement; one family, judged as "helps" claims by the one decision
    rule), beside each variant's runs reaching ``rate`` and their median steps to it."""
    from oymb.analysis.paper import HELPS
    from oymb.analysis.report import comparison_row, judged

    steps = steps_to(rate)
    rows, reached = [], []
    for name, part in runs.groupby("cell", sort=False):
        by = part.pivot(index="run", columns="variant", values="train_successes")
        for variant in [v for v in by.columns if v != baseline] if baseline in by else ():
            both = by[[variant, baseline]].dropna()
            rows.append({"cell": name, **comparison_row(both[variant].to_numpy(float),
                                                        both[baseline].to_numpy(float), HELPS, variant,
                                                        baseline, "zoo")})
            times = part.pivot(index="run", columns="variant", values=steps)
            reached.append({f"{v}_reached_{rate * 100:g}pct": int(times[v].notna().sum())
                            for v in (baseline, variant)} |
                           {f"{v}_median_{steps}": float(times[v].median()) for v in (baseline, variant)})
    if not rows:
        return pd.DataFrame()
    table = judged(rows).drop(columns=["claim", "claim_verdict", "runs_to_settle"])
    return pd.concat([table, pd.DataFrame(reached)], axis=1)
