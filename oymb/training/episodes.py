"""The episode record: each agent's episode count, successes and one tidy row per episode."""

from __future__ import annotations

import numpy as np
import pandas as pd

COLUMNS = [
    "task", "variant", "run", "episode", "steps", "success", "cumulative_successes",
    "epsilon", "lam", "nonzero_fraction", "real_fraction", "her_fraction", "loss",
]
"""The results CSV's columns (README.md, "The command line", says what each holds)."""

STEP_MEANS = ("loss", "nonzero_fraction", "real_fraction", "her_fraction")
"""Per-step quantities summed over an episode and reported as its mean."""

PRIORITISED_COLUMNS = ["weight", "beta"]
"""Added to the results of a job with a prioritised variant: the episode's mean importance
weight and its beta (NaN in the other variants' rows)."""


def goal_columns(goals: tuple[str, ...]) -> list[str]:
    """Added to the results of a multi-goal task (``goals``, more than one): the episode's goal,
    and per goal the mean share of each minibatch drawn from the real pool with that goal."""
    return ["goal", *(f"real_fraction_{g}" for g in goals)] if len(goals) > 1 else []


class EpisodeRecord:
    """Per agent: episodes finished, real-goal successes, the running episode's step sums,
    and a row for every finished episode."""

    def __init__(self, task: str, agents: list[tuple[str, int]], prioritised: list[bool] | None = None,
                 goals: tuple[str, ...] = ()):
        """``prioritised``: which agents' draws carry importance weights (default: none); with
        any, the rows gain ``PRIORITISED_COLUMNS``. ``goals``: the task's goals; with several,
        the rows gain ``goal_columns``."""
        n = len(agents)
        self.task, self.agents = task, agents
        self.prioritised = np.zeros(n, bool) if prioritised is None else np.asarray(prioritised, bool)
        self.goals = tuple(goals) if len(goals) > 1 else ()
        self.columns = (COLUMNS + (PRIORITISED_COLUMNS if self.prioritised.any() else [])
                        + goal_columns(self.goals))
        self.step_means = (list(STEP_MEANS) + (["weight"] if self.prioritised.any() else [])
                           + goal_columns(self.goals)[1:])
        self.episode = np.zeros(n, np.int64)
        """Episodes each agent has finished (the index of its running episode)."""
        self.successes = np.zeros(n, np.int64)
        self.steps = np.zeros(n, np.int64)
        """Steps of each agent's running episode."""
        self.updates = np.zeros(n, np.int64)
        """Updates of each agent in its running episode (its steps once it learns)."""
        self.sums = np.zeros((n, len(self.step_means)))
        """Each agent's running sums of ``step_means``."""
        self.rows: list[dict] = []

    def stepped(self, agents: slice | np.ndarray) -> None:
        """One step of ``agents``."""
        self.steps[agents] += 1

    def add_step(self, agents: slice | np.ndarray, per_step: np.ndarray) -> None:
        """One update of ``agents``: ``per_step`` holds their ``step_means``, one row each."""
        self.updates[agents] += 1
        self.sums[agents] += per_step

    def finish(self, a: int, success: bool, epsilon: float, facts: dict, goal: int = 0) -> dict:
        """Close agent ``a``'s running episode, played at ``epsilon`` for goal number ``goal``;
        ``facts`` are its sampler's (``lam``, and ``beta`` if prioritised). Returns its row."""
        variant, run = self.agents[a]
        steps = int(self.steps[a])
        means = self.sums[a] / self.updates[a] if self.updates[a] else np.full(len(self.sums[a]), np.nan)
        self.successes[a] += int(success)
        row = {
            "task": self.task,
            "variant": variant,
            "run": run,
            "episode": int(self.episode[a]),
            "steps": steps,
            "success": int(success),
            "cumulative_successes": int(self.successes[a]),
            "epsilon": epsilon,
            "lam": facts["lam"],
            **{name: float(m) for name, m in zip(self.step_means, means)},
        }
        if self.prioritised.any():
            row["beta"] = facts.get("beta", float("nan"))
            if not self.prioritised[a]:
                row["weight"] = float("nan")
        if self.goals:
            row["goal"] = self.goals[goal]
        self.rows.append(row)
        self.episode[a] += 1
        self.steps[a], self.updates[a], self.sums[a] = 0, 0, 0.0
        return row

    def frame(self) -> pd.DataFrame:
        """One row per (variant, run, episode) finished so far, in that order."""
        frame = pd.DataFrame(self.rows, columns=self.columns)
        return frame.sort_values(["variant", "run", "episode"], kind="stable").reset_index(drop=True)

    def state_dict(self) -> dict:
        return {
            "episode": self.episode.copy(), "successes": self.successes.copy(),
            "steps": self.steps.copy(), "updates": self.updates.copy(), "sums": self.sums.copy(),
            "rows": {c: np.array([r[c] for r in self.rows]) for c in self.columns},
        }

    def load_state_dict(self, state: dict) -> None:
        self.episode[:], self.successes[:] = state["episode"], state["successes"]
        self.steps[:], self.updates[:], self.sums[:] = state["steps"], state["updates"], state["sums"]
        columns = {c: state["rows"][c].tolist() for c in self.columns}
        self.rows = [dict(zip(self.columns, values)) for values in zip(*columns.values())]
