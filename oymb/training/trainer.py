"""Train every run of a task, under each of its variants, in one lockstep loop (docs/design.md,
"Lockstep training"; the same algorithm for one agent, written plainly: ``oymb.training.reference``).

Agent ``a`` is one (variant, run) pair. At every lockstep step each unfinished agent acts in
its own environment, stores the transition, draws a minibatch with its variant's sampler
(``oymb.core.variants``) and all agents take one batched Adam step. Each agent has its own episode
boundaries, epsilon, sampler state, target network and random stream, seeded from ``(seed,
run)`` only, so run ``i`` is paired across variants and no agent depends on another.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from oymb.core.agent import DQNStack
from oymb.core.buffer import HerReplayMemory
from oymb.core.sampler import Draw, Sampler, pool_positions
from oymb.core.schedules import Schedule
from oymb.core.variants import get_variant
from oymb.envs.goal_envs import goal_ids
from oymb.envs.tasks import Task
from oymb.training.config import TrainConfig, agent_seed
from oymb.training.divergence import DivergenceGuard
from oymb.training.env_group import EnvGroup
from oymb.training.episodes import EpisodeRecord
from oymb.training.heap import HeapTrimmer
from oymb.training.instruments import BatchDiagnostics, GreedyEvaluation


class AgentStreams:
    """Each agent's own random stream and the uniforms it drew for the current step: exploring?,
    the random action, then the minibatch's uniforms (one call per agent per step)."""

    def __init__(self, seeds: list[int], per_step: int):
        self.rngs = [np.random.default_rng(s) for s in seeds]
        self.uniforms = np.zeros((len(seeds), per_step))
        self._rows = list(self.uniforms)  # row views, filled in place

    def draw(self, agents: list[int]) -> None:
        for a in agents:
            self.rngs[a].random(out=self._rows[a])

    def state_dict(self) -> dict:
        return {"rngs": [r.bit_generator.state for r in self.rngs]}

    def load_state_dict(self, state: dict) -> None:
        for rng, saved in zip(self.rngs, state["rngs"]):
            rng.bit_generator.state = saved


class SamplerGroups:
    """One sampler per variant of a job, each over that variant's agents: agents are numbered
    variant by variant, ``runs`` each, so a variant's agents are one contiguous range."""

    def __init__(self, config, runs: int, schedule: Schedule | None = None):
        self.runs = runs
        self.names = config.variants
        self.groups: list[Sampler] = [
            get_variant(name).sampler_class(config, np.arange(i * runs, (i + 1) * runs), schedule)
            for i, name in enumerate(config.variants)
        ]
        self.prioritised = np.repeat([g.prioritised for g in self.groups], runs)

    def of(self, agent: int) -> Sampler:
        return self.groups[agent // self.runs]

    def _split(self, agents: np.ndarray) -> list[tuple[Sampler, slice]]:
        """Each sampler with the positions of its agents among ``agents`` (ascending)."""
        bounds = np.searchsorted(agents, np.arange(len(self.groups) + 1) * self.runs)
        return [(g, slice(lo, hi)) for g, lo, hi in zip(self.groups, bounds[:-1], bounds[1:]) if hi > lo]

    def sample(self, memory, uniforms: np.ndarray, agents: np.ndarray) -> Draw:
        """Each agent's minibatch from its own variant's sampler."""
        parts = self._split(agents)
        if len(parts) == 1:
            return parts[0][0].sample(memory, uniforms, agents)
        draws = [g.sample(memory, uniforms[at], agents[at]) for g, at in parts]
        if all(d.weights is None for d in draws):
            weights = None
        else:
            weights = np.concatenate([np.ones(d.indices.shape, np.float32) if d.weights is None
                                      else d.weights for d in draws])
        return Draw(*(np.concatenate(column) for column in zip(*(d[:4] for d in draws))), weights)

    def update_priorities(self, agents: np.ndarray, drawn: Draw, errors: np.ndarray) -> None:
        for g, at in self._split(agents):
            g.update_priorities(agents[at], drawn.indices[at], errors[at])

    def state_dict(self) -> dict:
        return {name: g.state_dict() for name, g in zip(self.names, self.groups)}

    def load_state_dict(self, state: dict) -> None:
        for name, g in zip(self.names, self.groups):
            g.load_state_dict(state[name])


class LockstepTrainer:
    """All runs and variants of one task, trained together; see the module docstring."""

    COMPONENTS = ("dqn", "memory", "samplers", "streams", "record", "envs", "diagnostics", "evaluation")
    """The parts whose ``state_dict`` makes up the trainer's."""

    def __init__(
        self,
        config: TrainConfig,
        schedule: Schedule | None = None,
        run_seeds: list[int] | None = None,
    ):
        """``schedule`` replaces the config's lambda schedule (e.g. Figure 1's manual one);
        ``run_seeds`` replaces the seeds derived from ``config.seed``, one per run."""
        self.config = config = config.resolve()
        self.task: Task = config.spec
        runs = list(config.run_indices)
        self.agents = [(v, r) for v in config.variants for r in runs]
        n = len(self.agents)
        run_seeds = run_seeds or [agent_seed(config.seed, r) for r in runs]
        seeds = [run_seeds[r - config.first_run] for _, r in self.agents]
        self.envs = EnvGroup(config.task, seeds)
        probe = self.envs.envs[0]
        obs_space = probe.observation_space["observation"]
        goal_space = probe.observation_space["desired_goal"]
        self.memory = HerReplayMemory(
            probe, n, config.capacity, self.task.episode_length, config.her_strategy, config.her_k,
            config.her_success,
        )
        dqn = self.task.dqn
        self.dqn = DQNStack(
            seeds,
            obs_space.shape[0] + goal_space.shape[0],
            int(probe.action_space.n),
            config.hidden,
            config.learning_rate,
            dqn.gamma,
            np.concatenate([obs_space.low, goal_space.low]),
            np.concatenate([obs_space.high, goal_space.high]),
            config.loss,
            config.max_grad_norm,
        )
        self.epsilon = config.epsilon_schedule()
        self.samplers = SamplerGroups(config, len(runs), schedule)
        self.streams = AgentStreams(seeds, 2 + config.batch_size)
        self.goal_set = probe.goal_set()
        """The task's real goals, one per row (``Task.goals``'s order)."""
        self.record = EpisodeRecord(config.task, self.agents, self.samplers.prioritised, self.task.goals)
        self.guard = DivergenceGuard(config.task, self.agents)
        self.heap = HeapTrimmer()
        self.diagnostics = BatchDiagnostics(self.agents, self.task.episode_length, config.batch_size,
                                            dqn.gamma)
        self.evaluation = (GreedyEvaluation(config.task, seeds, config.eval_episodes)
                           if config.eval_every else None)
        self.agent_steps = np.zeros(n, np.int64)
        """Steps each agent has taken, over all its episodes."""
        self.fresh = np.ones(n, bool)
        """Whether each agent's next action is the first of an episode."""
        self.obs = np.zeros((n, obs_space.shape[0]), np.float32)
        self.goal = np.zeros((n, goal_space.shape[0]), np.float32)
        """Each agent's desired goal in its running episode."""
        for a in range(n):
            self._begin(a, *self.envs.restart(a)[:3])

    @property
    def finished(self) -> np.ndarray:
        return self.record.episode >= self.config.episodes

    @property
    def total_episodes(self) -> int:
        return len(self.agents) * self.config.episodes

    @property
    def rows(self) -> list[dict]:
        return self.record.rows

    @property
    def successes(self) -> np.ndarray:
        return self.record.successes

    def _begin(self, a: int, obs: np.ndarray, achieved: np.ndarray, desired: np.ndarray) -> None:
        self.memory.start_episode(a, achieved)
        self.obs[a], self.goal[a] = obs, desired
        self.fresh[a] = True

    def _act(self, agents: np.ndarray, uniforms: np.ndarray) -> np.ndarray:
        """Epsilon-greedy actions of ``agents``: agent ``agents[i]`` explores when
        ``uniforms[i, 0]`` is below its epsilon, then takes the action ``uniforms[i, 1]`` picks
        uniformly."""
        inputs = np.concatenate([self.obs, self.goal], axis=1)[:, None, :]
        q = self.dqn.q_values(inputs)[agents, 0, :]
        episodes = self.record.episode[agents]
        self.guard.check("Q-value", q, agents, episodes)
        starting = self.fresh[agents]
        if starting.any():
            self.diagnostics.started(agents[starting], q[starting])
            self.fresh[agents] = False
        explore = uniforms[:, 0] < self.epsilon(episodes)
        random_action = np.floor(uniforms[:, 1] * q.shape[1]).astype(np.int64)
        return np.where(explore, random_action, q.argmax(axis=1))

    def step(self) -> list[dict]:
        """One lockstep step of every unfinished agent; returns the episode rows it completed."""
        agents = np.flatnonzero(~self.finished)
        if len(agents) == 0:
            return []
        # the agents' rows of per-agent arrays: a slice (no copies) while every agent runs
        sel = slice(None) if len(agents) == len(self.agents) else agents
        self.streams.draw(agents.tolist())
        uniforms = self.streams.uniforms[sel]
        actions = self._act(agents, uniforms)
        restart = self.record.episode[sel] < self.config.episodes - 1
        out = self.envs.step(agents, actions, restart)
        ended = out.terminated | out.truncated
        self.memory.add(
            agents, self.obs[sel], self.goal[sel], actions, out.reward, out.obs,
            out.terminated.astype(np.float32), out.achieved,
        )
        self.agent_steps[sel] += 1
        self.record.stepped(sel)
        self.diagnostics.rewarded(agents, out.reward)
        learning = self.agent_steps[sel] > self.config.learning_starts
        if learning.all():
            self._learn(agents, sel, uniforms)
        elif learning.any():
            self._learn(agents[learning], agents[learning], uniforms[learning])
        self.obs[sel] = out.obs
        done = agents[ended]
        rows = [self._end_episode(a, success=r == 1.0) for a, r in zip(done, out.reward[ended])]
        if self.config.target_update is not None:
            due = agents[self.agent_steps[sel] % self.config.target_update == 0]
            if len(due):
                self.dqn.sync_target(due, self.config.target_tau)
        if len(done):
            if self.config.target_update is None:
                self.dqn.sync_target(done, self.config.target_tau)
            self.dqn.freeze(done[self.finished[done]])
        for j, begun in out.restarted.items():
            self._begin(int(agents[j]), *begun[:3])
        self.heap.tick()
        return rows

    def _learn(self, agents: np.ndarray, sel, uniforms: np.ndarray) -> None:
        """One update of ``agents`` (their rows ``sel`` of the per-agent arrays) from their
        minibatches, drawn with ``uniforms``."""
        batch_size = self.config.batch_size
        drawn = self.samplers.sample(self.memory, uniforms[:, 2:], agents)
        batch = self.memory.gather(drawn.indices, agents)
        loss, errors = self.dqn.update(batch, agents, drawn.weights)
        self.guard.check("loss", loss, agents, self.record.episode[agents])
        self.samplers.update_priorities(agents, drawn, errors)
        self.diagnostics.updated(agents, drawn.indices, drawn.real, drawn.relabelled, errors)
        per_step = [loss, (batch.reward > 0).mean(axis=1), drawn.real / batch_size,
                    drawn.relabelled / batch_size]
        if drawn.weights is not None:
            per_step.append(drawn.weights.mean(axis=1))
        if self.record.goals:  # the real part's goals
            real = pool_positions(drawn.real, np.zeros_like(drawn.real), batch_size)[0]
            goal = goal_ids(batch.goal, self.goal_set)
            per_step.extend(((goal == g) & real).mean(axis=1) for g in range(len(self.goal_set)))
        self.record.add_step(sel, np.stack(per_step, axis=1))

    def _greedy(self, a: int):
        """Agent ``a``'s greedy action for an observation and goal."""
        def act(obs, goal):
            inputs = np.zeros((self.dqn.n_agents, 1, len(obs) + len(goal)), np.float32)
            inputs[a, 0] = np.concatenate([obs, goal])
            return int(self.dqn.q_values(inputs)[a, 0].argmax())
        return act

    def _end_episode(self, a: int, success: bool) -> dict:
        self.memory.end_episode(a, self.streams.rngs[a])
        episode = self.record.episode[a]
        sampler = self.samplers.of(a)
        goal = int(goal_ids(self.goal[a], self.goal_set)) if self.record.goals else 0
        row = self.record.finish(a, success, float(self.epsilon(episode)), sampler.facts(a), goal)
        sampler.end_episode(a, int(self.record.episode[a]))
        every = self.config.eval_every
        evaluation = (self.evaluation.evaluate(a, self._greedy(a), float(self.task.dqn.gamma))
                      if every and self.record.episode[a] % every == 0 else None)
        self.diagnostics.finish(a, int(episode), self.memory, evaluation)
        return row

    def run(self, after_step: Callable[[list[dict]], None] | None = None) -> pd.DataFrame:
        """The training loop: step until every agent has finished its episodes, calling
        ``after_step(rows)`` after each step with the episode rows it completed."""
        while not self.finished.all():
            rows = self.step()
            if after_step is not None:
                after_step(rows)
        return self.results()

    def close(self) -> None:
        """Close the agents' environments."""
        self.envs.close()
        if self.evaluation is not None:
            self.evaluation.close()

    def results(self) -> pd.DataFrame:
        """One row per (variant, run, episode) finished so far, in that order."""
        return self.record.frame()

    def diagnostics_frame(self) -> pd.DataFrame:
        """The diagnostics' row of every episode finished so far, in the results' order."""
        return self.diagnostics.frame()

    def state_dict(self, memory_since: np.ndarray | None = None) -> dict:
        """Every component's state, except the memory rows before ``memory_since`` (see
        :meth:`HerReplayMemory.state_dict`)."""
        state = {name: getattr(self, name).state_dict() for name in self.COMPONENTS
                 if name != "memory" and getattr(self, name) is not None}
        return {**state, "memory": self.memory.state_dict(memory_since), "obs": self.obs.copy(),
                "agent_steps": self.agent_steps.copy(), "fresh": self.fresh.copy()}

    def load_state_dicts(self, states: list[dict]) -> None:
        """Continue from saved states (a full one, then incremental ones), replaying each
        running environment's episode so it is exactly where it was."""
        last = states[-1]
        self.memory.load_state_dicts([s["memory"] for s in states])
        for name in self.COMPONENTS:
            if name not in ("memory", "envs") and getattr(self, name) is not None:
                getattr(self, name).load_state_dict(last[name])
        self.agent_steps[:], self.fresh[:] = last["agent_steps"], last["fresh"]
        for a, obs in self.envs.load_state_dict(last["envs"]).items():
            if not np.array_equal(obs, last["obs"][a]):
                raise RuntimeError(f"replaying agent {a}'s episode did not reproduce its state")
            self.obs[a], self.goal[a] = obs, self.envs.envs[a].desired
