"""Train every run of a task, under both variants, in one lockstep loop (SPEC sections 3-4).

Agent ``a`` is one (variant, run) pair. At every lockstep step each unfinished agent acts in
its own environment, stores the transition, draws a minibatch (uniform for ``her``, OYMB for
``oymb``) and all agents take one batched Adam step. Each agent has its own episode
boundaries, epsilon, lambda, target network and random stream, seeded from ``(seed, run)``
only, so run ``i`` is paired across variants and no agent depends on another.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from oymb.agent import DQNStack
from oymb.buffer import STRATEGIES, HerReplayMemory
from oymb.env_group import EnvGroup
from oymb.sampler import MultiplicativeSchedule, Schedule, draw
from oymb.tasks import Task, get_task

VARIANTS = ("her", "oymb")
COLUMNS = [
    "task", "variant", "run", "episode", "steps", "success", "cumulative_successes",
    "epsilon", "lam", "nonzero_fraction", "real_fraction", "her_fraction", "loss",
]


TRIM_EVERY = 1000
"""Lockstep steps between returns of freed heap memory to the system (see ``trim_heap``)."""


def _load_malloc_trim():
    try:
        return ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):  # not glibc: nothing to trim
        return None


_MALLOC_TRIM = _load_malloc_trim()


def trim_heap() -> None:
    """Hand freed heap memory back to the system (glibc's ``malloc_trim``).

    The update's many short-lived tensors fragment glibc's heap: measured here, a paper-scale
    LunarLander run's resident memory grew by about 0.2 MB per step without this (and was
    killed for memory after 16 minutes), and stays flat with it. It changes no number.
    """
    if _MALLOC_TRIM is not None:
        _MALLOC_TRIM(0)


class DivergenceError(RuntimeError):
    """A loss or Q-value stopped being finite."""


@dataclass(frozen=True)
class TrainConfig:
    """One lockstep training job; ``None`` fields take the task table's value."""

    task: str
    """Task name, a key of ``oymb.tasks.TASKS``."""
    runs: int | None = None
    """Runs per variant."""
    episodes: int | None = None
    """Episodes per run."""
    seed: int = 0
    """Root seed; run i is seeded from (seed, i) under every variant."""
    lam: float | None = None
    """OYMB's initial lambda."""
    delta: float | None = None
    """OYMB's per-episode multiplicative change of lambda."""
    lam_limit: float | None = None
    """OYMB's floor or cap on lambda."""
    variants: tuple[str, ...] = VARIANTS
    """Which variants to train: ``her`` (uniform sampling) and/or ``oymb``."""
    her_strategy: str = "final"
    """HER relabelling: ``final`` (the paper) or ``future``."""
    her_k: int = 4
    """Relabelled goals per step for the ``future`` strategy."""
    capacity: int | None = None
    """Memory slots per agent; default holds the whole run (SPEC section 4)."""
    batch_size: int | None = None
    """Minibatch size; default from the task's DQN settings."""

    def resolve(self) -> TrainConfig:
        """This config with every default filled in from the task table, validated."""
        task = get_task(self.task)
        copies = 1 + (self.her_k if self.her_strategy == "future" else 1)
        episodes = self.episodes if self.episodes is not None else task.episodes
        resolved = TrainConfig(
            task=self.task,
            runs=self.runs if self.runs is not None else task.runs,
            episodes=episodes,
            seed=self.seed,
            lam=self.lam if self.lam is not None else task.lam,
            delta=self.delta if self.delta is not None else task.delta,
            lam_limit=self.lam_limit if self.lam_limit is not None else task.lam_limit,
            variants=tuple(self.variants),
            her_strategy=self.her_strategy,
            her_k=self.her_k,
            capacity=(
                self.capacity if self.capacity is not None else copies * episodes * task.episode_length
            ),
            batch_size=self.batch_size if self.batch_size is not None else task.dqn.batch_size,
        )
        resolved.validate()
        return resolved

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first bad value and what is accepted."""
        for name in ("runs", "episodes", "capacity", "batch_size", "her_k"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if not self.variants or any(v not in VARIANTS for v in self.variants):
            raise ValueError(f"variants must be drawn from {VARIANTS}, got {self.variants!r}")
        if self.her_strategy not in STRATEGIES:
            raise ValueError(f"her_strategy must be one of {STRATEGIES}, got {self.her_strategy!r}")
        for name in ("lam", "delta", "lam_limit"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        self.schedule()
        if self.batch_size > self.capacity:
            raise ValueError(
                f"batch_size {self.batch_size} is larger than the memory capacity {self.capacity}"
            )
        copies = 1 + (self.her_k if self.her_strategy == "future" else 1)
        need = copies * get_task(self.task).episode_length
        if self.capacity < need:
            raise ValueError(f"capacity {self.capacity} is too small; need at least {need}")

    def schedule(self) -> Schedule:
        return MultiplicativeSchedule(self.lam, self.delta, self.lam_limit)

    def to_dict(self) -> dict:
        return asdict(self)


def agent_seed(seed: int, run: int) -> int:
    """The seed of run ``run`` (the same under every variant: paired runs)."""
    return int(np.random.SeedSequence([seed, run]).generate_state(1)[0])


EPISODE_SUMS = ("loss", "nonzero_fraction", "real_fraction", "her_fraction")
"""Per-step quantities summed over an episode and reported as its mean."""


class LockstepTrainer:
    """All runs and variants of one task, trained together; see the module docstring."""

    def __init__(
        self,
        config: TrainConfig,
        schedule: Schedule | None = None,
        run_seeds: list[int] | None = None,
    ):
        """``schedule`` replaces the config's lambda schedule (e.g. Figure 1's manual one);
        ``run_seeds`` replaces the seeds derived from ``config.seed``, one per run."""
        self.config = config = config.resolve()
        self.task: Task = get_task(config.task)
        self.schedule = schedule or config.schedule()
        self.agents = [(v, r) for v in config.variants for r in range(config.runs)]
        n = len(self.agents)
        run_seeds = run_seeds or [agent_seed(config.seed, r) for r in range(config.runs)]
        seeds = [run_seeds[r] for _, r in self.agents]
        self.envs = EnvGroup(config.task, seeds)
        probe = self.envs.envs[0]
        obs_space = probe.observation_space["observation"]
        goal_space = probe.observation_space["desired_goal"]
        self.memory = HerReplayMemory(
            probe, n, config.capacity, self.task.episode_length, config.her_strategy, config.her_k
        )
        dqn = self.task.dqn
        self.dqn = DQNStack(
            seeds,
            obs_space.shape[0] + goal_space.shape[0],
            int(probe.action_space.n),
            dqn.hidden,
            dqn.learning_rate,
            dqn.gamma,
            np.concatenate([obs_space.low, goal_space.low]),
            np.concatenate([obs_space.high, goal_space.high]),
        )
        self.rngs = [np.random.default_rng(s) for s in seeds]
        self.uniforms = np.zeros((n, 2 + config.batch_size))
        """Each agent's randomness of the current step, drawn from its own stream: exploring?,
        the random action, then the minibatch's uniforms."""
        self._uniform_rows = list(self.uniforms)  # row views, filled in place
        self.is_oymb = np.array([v == "oymb" for v, _ in self.agents])
        self.lam = np.where(self.is_oymb, self.schedule.initial(), 0.0)
        self.episode = np.zeros(n, np.int64)
        self.successes = np.zeros(n, np.int64)
        self.rows: list[dict] = []
        self._steps = 0
        # the running episode of each agent: its length, sums and actions (to replay it)
        self.ep_steps = np.zeros(n, np.int64)
        self.ep_sums = np.zeros((n, len(EPISODE_SUMS)))
        self.ep_actions = np.zeros((n, self.task.episode_length), np.int16)
        self.env_states: list[dict] = [{} for _ in range(n)]
        self.obs = np.zeros((n, obs_space.shape[0]), np.float32)
        self.goal = np.repeat(probe.desired[None], n, axis=0)
        for a in range(n):
            self._begin(a, *self.envs.restart(a))

    @property
    def finished(self) -> np.ndarray:
        return self.episode >= self.config.episodes

    @property
    def total_episodes(self) -> int:
        return len(self.agents) * self.config.episodes

    def epsilon(self, episode: np.ndarray) -> np.ndarray:
        """Linear from epsilon_start at the first episode to epsilon_end at the last."""
        d = self.task.dqn
        frac = np.asarray(episode, float) / max(self.config.episodes - 1, 1)
        return d.epsilon_start + (d.epsilon_end - d.epsilon_start) * np.minimum(frac, 1.0)

    def _begin(self, a: int, obs: np.ndarray, achieved: np.ndarray, env_state: dict) -> None:
        """Start agent a's episode; ``env_state`` (its env's random state before the reset)
        lets a resume replay the episode."""
        self.env_states[a] = env_state
        self.ep_steps[a], self.ep_sums[a] = 0, 0.0
        self.memory.start_episode(a, achieved)
        self.obs[a] = obs

    def _act(self, agents: np.ndarray, uniforms: np.ndarray) -> np.ndarray:
        """Epsilon-greedy actions of ``agents``: agent ``agents[i]`` explores when
        ``uniforms[i, 0]`` is below its epsilon, then takes the action ``uniforms[i, 1]`` picks
        uniformly."""
        inputs = np.concatenate([self.obs, self.goal], axis=1)[:, None, :]
        q = self.dqn.q_values(inputs)[agents, 0, :]
        bad = np.flatnonzero(~np.isfinite(q).all(axis=1))
        if len(bad):
            self._diverged(int(agents[bad[0]]), "Q-value")
        explore = uniforms[:, 0] < self.epsilon(self.episode[agents])
        random_action = np.floor(uniforms[:, 1] * q.shape[1]).astype(np.int64)
        return np.where(explore, random_action, q.argmax(axis=1))

    def _diverged(self, a: int, what: str) -> None:
        variant, run = self.agents[a]
        raise DivergenceError(
            f"non-finite {what} in task {self.config.task}, variant {variant}, run {run}, "
            f"episode {int(self.episode[a])}"
        )

    def step(self) -> list[dict]:
        """One lockstep step of every unfinished agent; returns the episode rows it completed."""
        agents = np.flatnonzero(~self.finished)
        if len(agents) == 0:
            return []
        # the agents' rows of per-agent arrays: a slice (no copies) while every agent runs
        sel = slice(None) if len(agents) == len(self.agents) else agents
        batch_size = self.config.batch_size
        for a in agents.tolist():
            self.rngs[a].random(out=self._uniform_rows[a])
        uniforms = self.uniforms[sel]
        actions = self._act(agents, uniforms)
        restart = self.episode[sel] < self.config.episodes - 1
        out = self.envs.step(agents, actions, restart)
        ended = out.terminated | out.truncated
        self.memory.add(
            agents, self.obs[sel], self.goal[sel], actions, out.reward, out.obs,
            out.terminated.astype(np.float32), out.achieved,
        )
        drawn = draw(self.memory, self.lam[sel], uniforms[:, 2:], agents)
        batch = self.memory.gather(drawn.indices, agents)
        loss = self.dqn.update(batch, agents)
        bad = np.flatnonzero(~np.isfinite(loss))
        if len(bad):
            self._diverged(int(agents[bad[0]]), "loss")
        per_step = np.stack([
            loss, (batch.reward > 0).mean(axis=1), drawn.n_real / batch_size,
            drawn.n_her / batch_size,
        ], axis=1)
        self.ep_actions[agents, self.ep_steps[sel]] = actions
        self.ep_steps[sel] += 1
        self.ep_sums[sel] += per_step
        self.obs[sel] = out.obs
        done = agents[ended]
        rows = [self._end_episode(a, success=r == 1.0) for a, r in zip(done, out.reward[ended])]
        if len(done):
            self.dqn.sync_target(done)
            self.dqn.freeze(done[self.finished[done]])
        for j, begun in out.restarted.items():
            self._begin(int(agents[j]), *begun)
        self.rows.extend(rows)
        self._steps += 1
        if self._steps % TRIM_EVERY == 0:
            trim_heap()
        return rows

    def _end_episode(self, a: int, success: bool) -> dict:
        variant, run = self.agents[a]
        steps, means = int(self.ep_steps[a]), self.ep_sums[a] / self.ep_steps[a]
        self.memory.end_episode(a, self.rngs[a])
        self.successes[a] += int(success)
        row = {
            "task": self.config.task,
            "variant": variant,
            "run": run,
            "episode": int(self.episode[a]),
            "steps": steps,
            "success": int(success),
            "cumulative_successes": int(self.successes[a]),
            "epsilon": float(self.epsilon(self.episode[a])),
            "lam": float(self.lam[a]) if self.is_oymb[a] else float("nan"),
            **{name: float(m) for name, m in zip(EPISODE_SUMS, means)},
        }
        self.episode[a] += 1
        if self.is_oymb[a]:
            self.lam[a] = self.schedule.next(self.lam[a : a + 1], self.episode[a : a + 1])[0]
        return row

    def run(self, progress=None) -> pd.DataFrame:
        """Train until every agent has finished its episodes; ``progress`` is a tqdm-like bar."""
        while not self.finished.all():
            rows = self.step()
            if progress is not None and rows:
                progress.update(len(rows))
                progress.set_postfix(successes=int(self.successes.sum()), refresh=False)
        return self.results()

    def close(self) -> None:
        """Close the agents' environments."""
        self.envs.close()

    def results(self) -> pd.DataFrame:
        """One row per (variant, run, episode) finished so far, in that order."""
        frame = pd.DataFrame(self.rows, columns=COLUMNS)
        return frame.sort_values(["variant", "run", "episode"], kind="stable").reset_index(
            drop=True
        )

    def state_dict(self, memory_since: np.ndarray | None = None) -> dict:
        """Everything needed to continue bit for bit, except the memory rows before
        ``memory_since`` (see :meth:`HerReplayMemory.state_dict`)."""
        return {
            "dqn": self.dqn.state_dict(),
            "memory": self.memory.state_dict(memory_since),
            "rngs": [r.bit_generator.state for r in self.rngs],
            "env_states": list(self.env_states),
            "lam": self.lam.copy(),
            "episode": self.episode.copy(),
            "successes": self.successes.copy(),
            "rows": list(self.rows),
            "episode_running": (self.ep_steps.copy(), self.ep_sums.copy(), self.ep_actions.copy()),
            "obs": self.obs.copy(),
        }

    def load_state_dicts(self, states: list[dict]) -> None:
        """Continue from saved states (a full one, then incremental ones), replaying each
        unfinished agent's current episode so its environment is exactly where it was."""
        last = states[-1]
        self.dqn.load_state_dict(last["dqn"])
        self.memory.load_state_dicts([s["memory"] for s in states])
        for rng, state in zip(self.rngs, last["rngs"]):
            rng.bit_generator.state = state
        self.lam[:], self.episode[:], self.successes[:] = last["lam"], last["episode"], last["successes"]
        self.rows = list(last["rows"])
        steps, sums, actions = last["episode_running"]
        self.ep_steps[:], self.ep_sums[:], self.ep_actions[:] = steps, sums, actions
        self.env_states = list(last["env_states"])
        for a in np.flatnonzero(~self.finished):
            actions = self.ep_actions[a, : self.ep_steps[a]]
            obs = self.envs.replay(a, self.env_states[a], actions)
            if not np.array_equal(obs, last["obs"][a]):
                raise RuntimeError(f"replaying agent {a}'s episode did not reproduce its state")
            self.obs[a] = obs
