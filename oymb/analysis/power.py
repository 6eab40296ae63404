"""Power of a paired comparison, for fixing a study's run counts before it runs (docs/design.md,
"Confirmatory study"): ``python -m oymb.analysis.power`` prints the confirmatory study's
estimates from the exploratory study's cells in ``data/study``.

A normal approximation on the paired differences of final successes: with standardised effect
d (their mean over their standard deviation, from earlier runs), n paired runs and a two-sided
test at level alpha, power = Phi(|d| sqrt(n) - z_(1 - alpha / 2)). Holm's first step tests at
alpha / m, so that level is the one a family of m tests must clear. The confirmatory study's run
counts were fixed by it; at a dozen runs it overstates the power of the paired t-test (``exact``:
the noncentral t, which the why-study's leads use) by about a tenth.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from scipy import stats

from oymb.analysis.confirm_report import finals
from oymb.experiments.result_files import read_verified_csv
from oymb.experiments.study import cell_paths, load_study


def effect(variant: np.ndarray, baseline: np.ndarray) -> float:
    """The paired differences' mean over their standard deviation."""
    d = np.asarray(variant, float) - np.asarray(baseline, float)
    return float(d.mean() / d.std(ddof=1))


def power(d: float, runs: int, alpha: float, exact: bool = False) -> float:
    """The chance a two-sided test at ``alpha`` finds an effect ``d`` with ``runs`` paired runs, in
    its direction (a verdict is "helps" or "hurts"; ``exact``: the paired t-test's, by the
    noncentral t; else the normal approximation)."""
    if not exact:
        return float(stats.norm.cdf(abs(d) * math.sqrt(runs) - stats.norm.ppf(1 - alpha / 2)))
    df, shift = runs - 1, abs(d) * math.sqrt(runs)
    return float(stats.nct.sf(stats.t.ppf(1 - alpha / 2, df), df, shift))


def permutation_floor(alpha: float) -> int:
    """The fewest paired runs whose exact paired permutation test (the decision rule's,
    ``oymb.analysis.stats``) can give a two-sided p below ``alpha`` at all: its smallest p is
    2 / 2^runs."""
    return max(2, math.floor(math.log2(2 / alpha)) + 1)


def runs_for(d: float, alpha: float, target: float = 0.8, exact: bool = False) -> int:
    """The paired runs that give ``target`` power against effect ``d`` at ``alpha`` (``exact`` as
    for ``power``: the fewest whose t-test power reaches ``target``, and never fewer than the
    permutation test needs, ``permutation_floor``)."""
    approximate = math.ceil(((stats.norm.ppf(1 - alpha / 2) + stats.norm.ppf(target)) / abs(d)) ** 2)
    if not exact:
        return approximate
    runs = max(permutation_floor(alpha), approximate)  # the t-test's power is below the normal one's
    while power(d, runs, alpha, exact=True) < target:
        runs += 1
    return runs


REPLICATION = {"A-lunarlander-gentle": 30, "C-robo-medium-lam-0.75": 20, "C-robo-hard-lam-0.05": 44}
"""The exploratory cells the replication repeats, and the runs studies/confirm.toml gives each."""


def main(study: str = "studies/beyond.toml", out: str = "data/study") -> None:
    cells = {cell.name: cell for cell in load_study(study)}
    alpha = 0.05 / len(REPLICATION)  # Holm's first step in the replication family
    for name, runs in REPLICATION.items():
        by = finals(read_verified_csv(*cell_paths(Path(out), cells[name])))
        d = effect(by["oymb"].to_numpy(), by["her"].to_numpy())
        print(f"{name}: d = {d:.2f} over {len(by)} runs; at {runs} runs and alpha {alpha:.4f} power "
              f"{power(d, runs, alpha):.2f}; 80% needs {runs_for(d, alpha)} runs")


if __name__ == "__main__":
    main(*sys.argv[1:])
