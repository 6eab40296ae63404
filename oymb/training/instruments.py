"""Instruments: what each agent's minibatches and values did over each episode, and how its
greedy policy does (docs/design.md, "Instruments").

``BatchDiagnostics`` reads what the trainer computed anyway (the drawn slots, their parts, the
TD errors, the acting Q-values) and changes nothing the results hold: a job's results CSV is
the same with and without it. Its rows go to a file beside the results,
``<name>.diagnostics.csv.gz``. ``GreedyEvaluation`` plays an agent's greedy policy on an
environment of its own, seeded apart from its training streams.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from oymb.core.buffer import HER, REAL

REAL_PART, RELABELLED_PART, REST_PART = 0, 1, 2
COLUMNS = [
    "variant", "run", "episode", "updates", "distinct_share",
    "real_reuse_mean", "real_reuse_max", "relabelled_reuse_mean", "relabelled_reuse_max",
    "real_pool", "relabelled_pool", "memory_size",
    "td_real", "td_relabelled", "td_rest", "q_start", "discounted_return",
    "eval_success", "eval_return",
]
"""Per episode: updates made; the mean share of distinct tuples in a minibatch; draws per
distinct tuple of the real and relabelled pools over the episode (mean and max: the reuse);
the pools' and the memory's sizes at its end; the mean |TD error| of each part of the batch; the
greedy value max_a Q(s0, g) at its start and its discounted return (over-estimation); and,
after an evaluation, the greedy policy's success rate and mean return."""


class BatchDiagnostics:
    """Per agent, sums over the running episode and its drawn slots; a row when it ends."""

    def __init__(self, agents: list[tuple[str, int]], episode_length: int, batch: int, gamma: float):
        n = len(agents)
        self.agents, self.gamma = agents, gamma
        self.slots = np.zeros((n, episode_length, batch), np.int64)
        """The slots each agent drew at each update of its running episode."""
        self.cuts = np.zeros((n, episode_length, 2), np.int64)
        """Where each of those minibatches' real part ends, and its relabelled part."""
        self.updates = np.zeros(n, np.int64)
        self.sums = np.zeros((n, 6))
        """The |TD| sum and count of the real, relabelled and rest parts."""
        self.q_start = np.full(n, np.nan)
        self.discount = np.ones(n)
        self.ret = np.zeros(n)
        self.rows: list[list] = []

    def started(self, agents: np.ndarray, q: np.ndarray) -> None:
        """``agents`` act for the first time in an episode, their Q-values ``q`` (agents, actions)."""
        self.q_start[agents] = q.max(axis=1)

    def updated(self, agents: np.ndarray, indices: np.ndarray, n_real: np.ndarray,
                n_relabelled: np.ndarray, errors: np.ndarray) -> None:
        """One update of ``agents`` on the slots ``indices`` (their parts by ``n_real`` and
        ``n_relabelled``) with TD errors ``errors``."""
        t = self.updates[agents]
        self.slots[agents, t] = indices
        self.cuts[agents, t, 0] = n_real
        self.cuts[agents, t, 1] = ends = n_real + n_relabelled
        self.updates[agents] += 1
        running = np.cumsum(np.abs(errors), axis=1)  # |TD| summed up to each position
        rows = np.arange(len(indices))
        real = np.where(n_real > 0, running[rows, n_real - 1], 0.0)
        upto = np.where(ends > 0, running[rows, ends - 1], 0.0)
        self.sums[agents] += np.stack([real, n_real, upto - real, n_relabelled, running[:, -1] - upto,
                                       indices.shape[1] - ends], axis=1)

    def rewarded(self, agents: np.ndarray, reward: np.ndarray) -> None:
        self.ret[agents] += self.discount[agents] * reward
        self.discount[agents] *= self.gamma

    def finish(self, a: int, episode: int, memory, evaluation: tuple[float, float] | None) -> None:
        """Agent ``a``'s episode ``episode`` ended: its row, and a fresh start."""
        n = int(self.updates[a])
        slots = self.slots[a, :n].reshape(-1)
        position = np.arange(self.slots.shape[2])[None, :]
        ends = self.cuts[a, :n]
        parts = np.where(position < ends[:, :1], REAL_PART,
                         np.where(position < ends[:, 1:], RELABELLED_PART, REST_PART)).reshape(-1)
        reuse = []
        for p in (REAL_PART, RELABELLED_PART):
            drawn = slots[parts == p]
            counts = np.unique(drawn, return_counts=True)[1] if len(drawn) else np.zeros(0)
            reuse += [counts.mean(), counts.max()] if len(counts) else [np.nan, np.nan]
        s = self.sums[a]
        td = [s[2 * k] / s[2 * k + 1] if s[2 * k + 1] else np.nan for k in range(3)]
        ordered = np.sort(self.slots[a, :n], axis=1)
        kinds = 1 + (ordered[:, 1:] != ordered[:, :-1]).sum(axis=1)
        distinct = kinds.mean() / self.slots.shape[2] if n else np.nan
        variant, run = self.agents[a]
        self.rows.append([variant, run, episode, n, distinct, *reuse,
                          int(memory.count[REAL][a]), int(memory.count[HER][a]), int(memory.size[a]),
                          *td, float(self.q_start[a]), float(self.ret[a]),
                          *(evaluation if evaluation is not None else (np.nan, np.nan))])
        self.updates[a], self.sums[a], self.q_start[a] = 0, 0.0, np.nan
        self.ret[a], self.discount[a] = 0.0, 1.0

    def frame(self) -> pd.DataFrame:
        frame = pd.DataFrame(self.rows, columns=COLUMNS)
        return frame.sort_values(["variant", "run", "episode"], kind="stable").reset_index(drop=True)

    def state_dict(self) -> dict:
        rows = self.frame() if self.rows else pd.DataFrame(columns=COLUMNS)
        return {"slots": self.slots.copy(), "cuts": self.cuts.copy(), "updates": self.updates.copy(),
                "sums": self.sums.copy(), "q_start": self.q_start.copy(), "discount": self.discount.copy(),
                "ret": self.ret.copy(),
                "variants": np.array(rows.variant.tolist(), dtype=str),
                "values": rows.drop(columns="variant").to_numpy(np.float64)}

    def load_state_dict(self, state: dict) -> None:
        for name in ("slots", "cuts", "updates", "sums", "q_start", "discount", "ret"):
            getattr(self, name)[:] = state[name]
        self.rows = []
        integer = {"run", "episode", "updates", "real_pool", "relabelled_pool", "memory_size"}
        values = np.asarray(state["values"]).reshape(-1, len(COLUMNS) - 1)
        for variant, row in zip(state["variants"].tolist(), values):
            self.rows.append([variant] + [int(v) if c in integer else float(v)
                                          for c, v in zip(COLUMNS[1:], row)])


class GreedyEvaluation:
    """Each agent's greedy policy, played on an environment of its own: seeded from (the agent's
    seed, 1), apart from everything its training draws."""

    def __init__(self, task: str, seeds: list[int], episodes: int):
        from oymb.training.env_group import EnvGroup

        self.episodes = episodes
        self.envs = EnvGroup(task, [int(np.random.SeedSequence([s, 1]).generate_state(1)[0]) for s in seeds])

    def evaluate(self, a: int, greedy, gamma: float) -> tuple[float, float]:
        """Agent ``a``'s success rate and mean discounted return over ``episodes`` greedy
        episodes; ``greedy(obs, goal)`` is its action."""
        env = self.envs.envs[a]
        successes, returns = 0, []
        for _ in range(self.episodes):
            obs, _ = env.reset()
            done, ret, discount, reward = False, 0.0, 1.0, 0.0
            while not done:
                action = greedy(obs["observation"], obs["desired_goal"])
                obs, reward, terminated, truncated, _ = env.step(action)
                ret += discount * float(reward)
                discount *= gamma
                done = terminated or truncated
            successes += int(reward == 1.0)
            returns.append(ret)
        return successes / self.episodes, float(np.mean(returns))

    def state_dict(self) -> dict:
        return {"rng": [env.unwrapped.np_random.bit_generator.state for env in self.envs.envs]}

    def load_state_dict(self, state: dict) -> None:
        for env, saved in zip(self.envs.envs, state["rng"]):
            env.unwrapped.np_random.bit_generator.state = saved

    def close(self) -> None:
        self.envs.close()
