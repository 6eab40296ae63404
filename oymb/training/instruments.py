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
        self.parts = np.zeros((n, episode_length, batch), np.int8)
        self.updates = np.zeros(n, np.int64)
        self.sums = np.zeros((n, 7))
        """distinct share, |TD| and count of the real, relabelled and rest parts."""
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
        position = np.arange(indices.shape[1])[None, :]
        part = np.where(position < n_real[:, None], REAL_PART,
                        np.where(position < (n_real + n_relabelled)[:, None], RELABELLED_PART, REST_PART))
        t = self.updates[agents]
        self.slots[agents, t] = indices
        self.parts[agents, t] = part
        self.updates[agents] += 1
        ordered = np.sort(indices, axis=1)
        distinct = 1 + (ordered[:, 1:] != ordered[:, :-1]).sum(axis=1)
        size = np.abs(errors)
        sums = [distinct / indices.shape[1]]
        for p in (REAL_PART, RELABELLED_PART, REST_PART):
            mask = part == p
            sums += [(size * mask).sum(axis=1), mask.sum(axis=1)]
        self.sums[agents] += np.stack(sums, axis=1)

    def rewarded(self, agents: np.ndarray, reward: np.ndarray) -> None:
        self.ret[agents] += self.discount[agents] * reward
        self.discount[agents] *= self.gamma

    def finish(self, a: int, episode: int, memory, evaluation: tuple[float, float] | None) -> None:
        """Agent ``a``'s episode ``episode`` ended: its row, and a fresh start."""
        n = int(self.updates[a])
        slots, parts = self.slots[a, :n].reshape(-1), self.parts[a, :n].reshape(-1)
        reuse = []
        for p in (REAL_PART, RELABELLED_PART):
            drawn = slots[parts == p]
            counts = np.unique(drawn, return_counts=True)[1] if len(drawn) else np.zeros(0)
            reuse += [counts.mean(), counts.max()] if len(counts) else [np.nan, np.nan]
        s = self.sums[a]
        td = [s[1 + 2 * k] / s[2 + 2 * k] if s[2 + 2 * k] else np.nan for k in range(3)]
        variant, run = self.agents[a]
        self.rows.append([variant, run, episode, n, s[0] / n if n else np.nan, *reuse,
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
        return {"slots": self.slots.copy(), "parts": self.parts.copy(), "updates": self.updates.copy(),
                "sums": self.sums.copy(), "q_start": self.q_start.copy(), "discount": self.discount.copy(),
                "ret": self.ret.copy(),
                "variants": np.array(rows.variant.tolist(), dtype=str),
                "values": rows.drop(columns="variant").to_numpy(np.float64)}

    def load_state_dict(self, state: dict) -> None:
        for name in ("slots", "parts", "updates", "sums", "q_start", "discount", "ret"):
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
