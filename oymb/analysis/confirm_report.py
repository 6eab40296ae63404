"""The confirmatory study's tables, computed from its cells and
the hypotheses its file registered (``studies/confirm.toml``; docs/design.md, "Confirmatory
study").

Every comparison of a hypothesis is judged against its claim (a "helps" claim unless it says
otherwise) by the one decision rule (``oymb.analysis.stats.decide``), its p-values Holm-adjusted
within the hypothesis's family. The metric, unless a hypothesis names another, is each run's final
cumulative real-goal successes: for a Stable-Baselines3 cell, the successes within its step
budget. The other tables (random play, per-goal successes, steps to a success rate) are read
alongside and test nothing.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from oymb.analysis.paper import AT_LEAST_AS_WELL, HELPS, Claim
from oymb.analysis.report import comparison_row, judged
from oymb.analysis.zoo_report import RATE
from oymb.envs.tasks import make_goal_env
from oymb.experiments.study import METRICS, Cell, Hypothesis

CLAIMED = {"helps": HELPS, "non-inferior": AT_LEAST_AS_WELL,
           "keeps-half": Claim("keeps more than half of the gain", "helps")}
"""The claim each hypothesis's ``claim`` (``oymb.experiments.study.CLAIMS``) is judged as."""


def finals(frame: pd.DataFrame) -> pd.DataFrame:
    """Each run's cumulative successes at its last episode: one row per run, a column per variant."""
    last = frame.sort_values("episode", kind="stable").groupby(["variant", "run"]).tail(1)
    return last.pivot(index="run", columns="variant", values="cumulative_successes")


def evaluations(frame: pd.DataFrame, diagnostics: pd.DataFrame | None) -> pd.DataFrame:
    """Every greedy evaluation of a cell, one row per variant, run and evaluation in order: a zoo
    cell's rows of phase "eval", any other cell's diagnostics rows that evaluated."""
    if "phase" in frame.columns:
        found = frame[frame.phase == "eval"]
    elif diagnostics is not None and "eval_success" in diagnostics.columns:
        found = diagnostics[diagnostics.eval_success.notna()]
    else:
        raise ValueError("the cell has no greedy evaluations: its runs were trained with eval_every = 0")
    clock = "timesteps" if "timesteps" in found.columns else "episode"
    return found.sort_values(["variant", "run", clock], kind="stable")


def run_values(frame: pd.DataFrame, diagnostics: pd.DataFrame | None, metric: str) -> pd.DataFrame:
    """Each run's value of ``metric`` (``oymb.experiments.study.METRICS``): one row per run, a
    column per variant."""
    if metric == "final_successes":
        return finals(frame[frame.phase == "train"] if "phase" in frame.columns else frame)
    evaluated = evaluations(frame, diagnostics)
    if metric == "eval_success":
        last = evaluated.groupby(["variant", "run"]).tail(1)
        return last.pivot(index="run", columns="variant", values="eval_success")
    if metric != "steps_to_eval_success":
        raise ValueError(f"unknown metric {metric!r}; expected one of {', '.join(METRICS)}")
    budget = frame.groupby(["variant", "run"]).timesteps.max()
    reached = evaluated[evaluated.eval_success >= RATE].groupby(["variant", "run"]).timesteps.first()
    return reached.reindex(budget.index).fillna(budget).unstack("variant")


def hypothesis_table(cells: dict[str, pd.DataFrame], hypotheses: list[Hypothesis],
                     diagnostics: dict[str, pd.DataFrame | None] | None = None) -> pd.DataFrame:
    """One row per hypothesis, cell and comparison: the ratio with its paired BCa interval, raw
    and Holm-adjusted p (within the family), the probability of improvement and the verdict (and,
    where a hypothesis claims non-inferiority or half the gain, each comparison's claim and
    whether it holds). A hypothesis judged by a greedy evaluation metric reads ``diagnostics``
    (each cell's, by name; a zoo cell's evaluations are in its rows).

    Steps to a success rate are judged as speed: the ratio is the baseline's mean steps over the
    variant's, so above 1 is faster. "keeps-half" compares the variant with the midpoint of the
    box and the baseline run by run, (box + baseline) / 2: above it is more than half of the box's
    gain kept."""
    rows = []
    for h in hypotheses:
        for name in h.cells:
            by = run_values(cells[name], (diagnostics or {}).get(name), h.metric)
            for arms in h.compare:
                both = by[list(arms)].dropna()
                variant, baseline = both[arms[0]].to_numpy(float), both[arms[-1]].to_numpy(float)
                label = arms[-1]
                if h.claim == "keeps-half":
                    baseline = (both[arms[1]].to_numpy(float) + baseline) / 2
                    label = f"({arms[1]} + {arms[-1]}) / 2"
                if h.metric == "steps_to_eval_success":
                    row = comparison_row(baseline, variant, CLAIMED[h.claim], arms[0], label, h.family)
                    row.update(baseline_final_mean=row["variant_final_mean"],
                               variant_final_mean=row["baseline_final_mean"])
                else:
                    row = comparison_row(variant, baseline, CLAIMED[h.claim], arms[0], label, h.family)
                rows.append({"hypothesis": h.name, "cell": name, "metric": h.metric, **row})
    table = judged(rows)
    if all(h.claim == "helps" for h in hypotheses):  # the verdict says it all
        table = table.drop(columns=["claim", "claim_verdict"])
    if all(h.metric == "final_successes" for h in hypotheses):
        table = table.drop(columns=["metric"])
    return table


def make_env(cell: Cell):
    """The cell's environment, as its runs make it."""
    if cell.runner == "lockstep":
        return make_goal_env(cell.config.task)
    from oymb.experiments.sb3_runner import make_env as sb3_env

    return sb3_env(cell.config)


def environment(cell: Cell) -> str:
    """What a cell's environment is (cells with the same one share their random play)."""
    config = cell.config
    return config.task if cell.runner == "lockstep" else f"{config.env} {sorted(config.env_kwargs.items())}"


def random_play(cell: Cell, episodes: int = 200, seed: int = 0) -> float:
    """The share of ``episodes`` of uniformly random actions that end in a real-goal success
    (``info["is_success"]`` at the episode's last step), from ``seed``: how rare successes are."""
    env = make_env(cell)
    env.action_space.seed(seed)
    successes = 0
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        while True:
            _, _, terminated, truncated, info = env.step(env.action_space.sample())
            if terminated or truncated:
                break
        successes += bool(info.get("is_success", False))
    env.close()
    return successes / episodes


def difficulty_table(study: list[Cell], table: pd.DataFrame, episodes: int = 200) -> pd.DataFrame:
    """Each OYMB-against-HER comparison of ``table`` beside its cell's random-play success rate
    and, for SB3 cells, the share of successful tuples in each buffer's batches (lockstep
    cells: the share of non-zero rewards, ``nonzero_fraction``)."""
    by_name = {cell.name: cell for cell in study}
    played: dict[str, float] = {}
    rows = []
    for r in table[(table.variant == "oymb") & (table.baseline == "her")].to_dict("records"):
        cell = by_name[r["cell"]]
        key = environment(cell)
        if key not in played:
            played[key] = random_play(cell, episodes)
        config = cell.config
        rows.append({"cell": r["cell"], "runner": cell.runner,
                     "n_bits": config.env_kwargs.get("n_bits", np.nan) if cell.runner == "sb3" else np.nan,
                     "her_strategy": config.her_strategy, "random_play_success": played[key],
                     **{k: r[k] for k in ("ratio", "ratio_ci_low", "ratio_ci_high", "p_holm", "verdict")}})
    return pd.DataFrame(rows)


def batch_success(cells: dict[str, pd.DataFrame], study: list[Cell]) -> pd.DataFrame:
    """Per cell and variant, the mean share of successful tuples in its minibatches."""
    rows = []
    for cell in study:
        column = "batch_success" if cell.runner == "sb3" else "nonzero_fraction"
        for variant, share in cells[cell.name].groupby("variant")[column].mean().items():
            rows.append({"cell": cell.name, "variant": variant, "batch_success": share})
    return pd.DataFrame(rows)


def goal_table(frame: pd.DataFrame) -> pd.DataFrame:
    """A multi-goal cell's episodes and successes per variant and goal: mean per run, and the
    share of that goal's episodes that succeeded."""
    runs = frame.groupby("variant").run.nunique()
    grouped = frame.groupby(["variant", "goal"], sort=False).success.agg(["size", "sum"]).reset_index()
    grouped["episodes_per_run"] = grouped["size"] / grouped.variant.map(runs)
    grouped["successes_per_run"] = grouped["sum"] / grouped.variant.map(runs)
    grouped["success_rate"] = grouped["sum"] / grouped["size"]
    return grouped.drop(columns=["size", "sum"])


def steps_to_rate(frame: pd.DataFrame, rate: float = 0.9, window: int = 20) -> pd.DataFrame:
    """Per variant and run, the environment steps at which the success rate over its last
    ``window`` episodes first reached ``rate`` (NaN if it never did within the budget)."""
    rows = []
    for (variant, run), part in frame.sort_values("episode").groupby(["variant", "run"]):
        rolling = part.success.rolling(window).mean().to_numpy()
        reached = np.flatnonzero(rolling >= rate)
        steps = float(part.timesteps.to_numpy()[reached[0]]) if len(reached) else np.nan
        rows.append({"variant": variant, "run": run, "steps": steps})
    return pd.DataFrame(rows)



def steps_table(frame: pd.DataFrame, rate: float = 0.9, window: int = 20) -> pd.DataFrame:
    """Per variant, ``steps_to_rate`` summarised: runs, how many reached the rate, and the median
    and mean steps of those that did."""
    steps = steps_to_rate(frame, rate, window).groupby("variant").steps
    return steps.agg(runs="size", reached=lambda s: int(s.notna().sum()), median="median",
                     mean="mean").reset_index()


def learning_table(cells: dict[str, pd.DataFrame], last: int = 50) -> pd.DataFrame:
    """Per cell and variant, when and how its runs learned: the runs, those that never reached
    the real goal, the median episode of a run's first real-goal success (over the runs that
    had one) and the success rate over each run's last ``last`` episodes."""
    rows = []
    for name, frame in cells.items():
        for variant, part in frame.sort_values("episode", kind="stable").groupby("variant", sort=False):
            runs = part.groupby("run", sort=False)
            first = runs.apply(lambda r: r.episode[r.success > 0].min(), include_groups=False)
            rows.append({"cell": name, "variant": variant, "runs": runs.ngroups,
                         "never": int(first.isna().sum()), "first_success_median": float(first.median()),
                         f"last{last}_success": float(runs.tail(last).success.mean())})
    return pd.DataFrame(rows)
