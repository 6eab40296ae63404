"""The paper's algorithm for one agent, written plainly: DQN + HER, its minibatches drawn
uniformly, by the OYMB box (its real part pooled or split across goals), by prioritised
replay, or by the box with the rest prioritised.

Read this first (docs/design.md says why each choice). It is one loop in the manner of
CleanRL's ``dqn.py``: an ``nn.Module``, ``torch.optim.Adam`` and autograd, on the project's own
memory (``HerReplayMemory``) and box (``draw``), with prioritised replay kept in a plain array
(``Priorities``). ``oymb.training.trainer`` computes the same thing for many agents at once, with
speed-ups; ``tests/test_reference.py`` trains both from one seed and checks that actions,
losses and weights agree.
"""

from __future__ import annotations

import copy
from typing import NamedTuple

import numpy as np
import pandas as pd
import torch
from torch import nn

from oymb.core.agent import init_layers
from oymb.core.buffer import HER, REAL, HerReplayMemory
from oymb.core.cap import CAP
from oymb.core.sampler import draw
from oymb.core.samplers.one_pool import draw_from
from oymb.core.schedules import Schedule
from oymb.core.variants import VARIANTS
from oymb.envs.goal_envs import goal_ids
from oymb.envs.tasks import make_goal_env
from oymb.training.config import TrainConfig, agent_seed
from oymb.training.episodes import COLUMNS, PRIORITISED_COLUMNS, STEP_MEANS, goal_columns


class QNetwork(nn.Module):
    """Q(s || g, .): dense ReLU layers on inputs scaled to [-1, 1] by the spaces' bounds."""

    def __init__(self, low: np.ndarray, high: np.ndarray, hidden: tuple[int, ...], n_actions: int,
                 seed: int):
        super().__init__()
        sizes = [len(low), *hidden, n_actions]
        self.register_buffer("centre", torch.as_tensor((high + low) / 2, dtype=torch.float32))
        self.register_buffer("half_range", torch.as_tensor((high - low) / 2, dtype=torch.float32))
        self.layers = nn.ModuleList(nn.Linear(i, o) for i, o in zip(sizes[:-1], sizes[1:]))
        params = init_layers(sizes, seed)  # nn.Linear's initialisation, from the run's seed
        with torch.no_grad():
            for layer, w, b in zip(self.layers, params[::2], params[1::2]):
                layer.weight.copy_(w.T)
                layer.bias.copy_(b[0])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = (x - self.centre) / self.half_range
        for layer in self.layers[:-1]:
            x = torch.relu(layer(x))
        return self.layers[-1](x)


class Priorities:
    """Prioritised replay's priorities over one agent's memory slots, as a plain array
    (Schaul et al. 2016, proportional; the trainer keeps the same numbers in sum trees)."""

    def __init__(self, capacity: int, alpha: float, eps: float):
        self.p = np.zeros(capacity)
        self.alpha, self.eps = alpha, eps
        self.largest = 1.0  # new tuples enter at the largest priority so far
        self.seen = 0  # tuples the memory had written when new slots were last taken in

    def admit(self, memory: HerReplayMemory) -> None:
        """Give every slot written since the last call the largest priority."""
        added = int(memory.added[0])
        new = min(added - self.seen, memory.capacity)
        self.p[(added - new + np.arange(new)) % memory.capacity] = self.largest
        self.seen = added

    def draw(self, u: np.ndarray, size: int, beta: float, part: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Slot i with probability p_i / sum p for each uniform; weights (N P(i))^-beta over
        the positions ``part``, divided by their largest (1 elsewhere)."""
        cumulative = np.cumsum(self.p[:size])
        slots = np.minimum(np.searchsorted(cumulative, u * cumulative[-1], side="right"), size - 1)
        weights = (size * self.p[slots] / cumulative[-1]) ** -beta
        weights = np.where(part, weights, 0.0)
        weights = np.where(part, weights / weights.max() if part.any() else 1.0, 1.0)
        return slots, weights

    def update(self, slots: np.ndarray, td_errors: np.ndarray) -> None:
        self.p[slots] = (np.abs(td_errors.astype(np.float64)) + self.eps) ** self.alpha
        self.largest = max(self.largest, float(self.p[slots].max()))


class Implemented(NamedTuple):
    """What one variant's minibatches are, in this loop's terms."""

    box: bool
    """OYMB's guaranteed share at lambda, on the schedule (else lambda 0: uniform)."""
    prioritised: bool
    """The rest of the batch drawn by priority, the loss importance-weighted."""
    per_goal: bool
    """The box's real part split equally across the goals."""
    pool: str | None = None
    """The one success pool the guaranteed share comes from (None: both, real first)."""
    capped: bool = False
    """The guaranteed share at most CAP times the memory's share of successes (HER's own)."""


IMPLEMENTED: dict[str, Implemented] = {
    "her": Implemented(box=False, prioritised=False, per_goal=False),
    "oymb": Implemented(box=True, prioritised=False, per_goal=False),
    "per": Implemented(box=False, prioritised=True, per_goal=False),
    "oymb-per": Implemented(box=True, prioritised=True, per_goal=False),
    "oymb-goals": Implemented(box=True, prioritised=False, per_goal=True),
    "oymb-real": Implemented(box=True, prioritised=False, per_goal=False, pool="real"),
    "oymb-her": Implemented(box=True, prioritised=False, per_goal=False, pool="relabelled"),
    "oymb-capped": Implemented(box=True, prioritised=False, per_goal=False, capped=True),
}
"""Every variant this agent implements, spelled out: nothing is inferred from a variant's
settings or sampler, so a new sampler is refused here until its reference is written."""


def implemented(variant: str) -> Implemented:
    """``IMPLEMENTED[variant]``; ``ValueError`` in one line for any other variant."""
    if variant not in IMPLEMENTED:
        known = "a registered variant" if variant in VARIANTS else "not a registered variant either"
        raise ValueError(f"the reference agent does not implement variant {variant!r} ({known}); it "
                         f"implements {', '.join(IMPLEMENTED)} (its loop is oymb/training/reference.py)")
    return IMPLEMENTED[variant]


class ReferenceRun(NamedTuple):
    frame: pd.DataFrame
    """One row per episode, the lockstep trainer's columns."""
    network: QNetwork
    actions: list[int]
    """Every action taken, in order."""
    losses: list[float]
    """Every update's TD loss (before its Adam step), in order."""


def train_reference(config: TrainConfig, run: int = 0, variant: str = "oymb",
                    schedule: Schedule | None = None) -> ReferenceRun:
    """Train run ``run`` of ``config`` under ``variant`` (a name in ``oymb.core.variants``) alone."""
    config = config.resolve()
    task = config.spec
    uses_box, prioritised, split, one_pool, cap = implemented(variant)
    seed = agent_seed(config.seed, run)
    env = make_goal_env(config.task)
    spaces = env.observation_space
    low = np.concatenate([spaces["observation"].low, spaces["desired_goal"].low])
    high = np.concatenate([spaces["observation"].high, spaces["desired_goal"].high])
    n_actions = int(env.action_space.n)
    goal_set = env.goal_set()  # the task's real goals: one, or robo-multi's three
    many_goals = len(goal_set) > 1
    q_network = QNetwork(low, high, config.hidden, n_actions, seed)
    target_network = copy.deepcopy(q_network)
    optimizer = torch.optim.Adam(q_network.parameters(), lr=config.learning_rate)
    memory = HerReplayMemory(env, 1, config.capacity, task.episode_length, config.her_strategy,
                             config.her_k, config.her_success)
    priorities = Priorities(config.capacity, config.per_alpha, config.per_eps)
    rng = np.random.default_rng(seed)  # the agent's own stream: actions, minibatches, HER
    epsilon = config.epsilon_schedule()
    schedule = schedule or config.schedule()
    lam = schedule.initial() if uses_box else 0.0  # lambda 0: vanilla HER (uniform)
    B, gamma = config.batch_size, task.dqn.gamma
    rows, actions, losses, successes = [], [], [], 0
    t = 0  # the agent's steps over all its episodes

    def update_target():  # a copy, or Polyak's average at tau < 1
        with torch.no_grad():
            for kept, online in zip(target_network.parameters(), q_network.parameters()):
                kept.copy_(online if config.target_tau == 1.0
                           else config.target_tau * online + (1.0 - config.target_tau) * kept)

    for episode in range(config.episodes):
        beta = config.per_beta + (1 - config.per_beta) * min(1.0, episode / max(1, config.episodes - 1))
        obs, _ = env.reset(seed=seed if episode == 0 else None)
        memory.start_episode(0, obs["achieved_goal"])
        goal = obs["desired_goal"]  # this episode's real goal
        sums, steps, updates = np.zeros(5 + len(goal_set)), 0, 0
        while True:
            u = rng.random(2 + B)  # explore?, the random action, the minibatch's uniforms
            if u[0] < epsilon(episode):
                action = int(np.floor(u[1] * n_actions))
            else:
                with torch.no_grad():
                    x = torch.from_numpy(np.concatenate([obs["observation"], goal]))
                    action = int(q_network(x).argmax())
            next_obs, reward, terminated, truncated, _ = env.step(action)
            memory.add(np.array([0]), obs["observation"][None], goal[None], np.array([action]),
                       np.array([reward], np.float32), next_obs["observation"][None],
                       np.array([terminated], np.float32), next_obs["achieved_goal"][None])
            actions.append(action)
            t += 1
            steps += 1
            obs = next_obs
            if t <= config.learning_starts:  # no update yet; the target still moves on schedule
                if config.target_update is not None and t % config.target_update == 0:
                    update_target()
                if terminated or truncated:
                    break
                continue

            # one Adam step on a minibatch: the OYMB box at lambda, the rest uniform or prioritised
            share = lam
            if cap:  # at most CAP times the share of successes a uniform draw holds
                share = min(lam, CAP * ((memory.count[REAL][0] + memory.count[HER][0]) / memory.size[0]))
            if one_pool:  # the other pool counted empty
                drawn = draw_from(memory, one_pool, np.array([share]), u[None, 2:], np.array([0]))
            else:
                drawn = draw(memory, np.array([share]), u[None, 2:], goal_set=goal_set if split else None)
            indices, weights = drawn.indices[0], np.ones(B)
            if prioritised:
                priorities.admit(memory)
                rest = np.arange(B) >= drawn.real[0] + drawn.relabelled[0]
                slots, weights = priorities.draw(u[2:], int(memory.size[0]), beta, rest)
                indices = np.where(rest, slots, indices)
            batch = memory.gather(indices[None])
            s = torch.from_numpy(np.concatenate([batch.obs[0], batch.goal[0]], axis=1))
            s_next = torch.from_numpy(np.concatenate([batch.next_obs[0], batch.goal[0]], axis=1))
            reward_b, done_b = torch.from_numpy(batch.reward[0]), torch.from_numpy(batch.terminated[0])
            with torch.no_grad():  # bootstrap through truncation, not through termination
                td_target = reward_b + gamma * (1 - done_b) * target_network(s_next).max(dim=1).values
            q_taken = q_network(s).gather(1, torch.from_numpy(batch.action[0])[:, None]).squeeze(1)
            if config.loss == "huber":  # Stable-Baselines3's smooth L1
                per_tuple = nn.functional.smooth_l1_loss(q_taken, td_target, reduction="none")
            else:
                per_tuple = (q_taken - td_target) ** 2
            if prioritised:  # importance-weighted TD losses
                loss = (torch.from_numpy(weights.astype(np.float32)) * per_tuple).mean()
            elif config.loss == "huber":
                loss = per_tuple.mean()
            else:
                loss = nn.functional.mse_loss(q_taken, td_target)
            optimizer.zero_grad()
            loss.backward()
            if config.max_grad_norm is not None:
                nn.utils.clip_grad_norm_(q_network.parameters(), config.max_grad_norm)
            optimizer.step()
            if config.target_update is not None and t % config.target_update == 0:
                update_target()
            if prioritised:
                priorities.update(indices, (q_taken - td_target).detach().numpy())

            losses.append(loss.item())
            real_goal = goal_ids(batch.goal[0, : drawn.real[0]], goal_set)  # the real part's goals
            sums += (loss.item(), (batch.reward[0] > 0).mean(), drawn.real[0] / B, drawn.relabelled[0] / B,
                     weights.astype(np.float32).mean(), *np.bincount(real_goal, minlength=len(goal_set)) / B)
            updates += 1
            if terminated or truncated:
                break

        memory.end_episode(0, rng)  # HER: store the episode again under relabelled goals
        if config.target_update is None:  # the paper's: at each episode's end
            update_target()
        successes += int(reward == 1.0)
        rows.append({
            "task": config.task, "variant": variant, "run": run, "episode": episode, "steps": steps,
            "success": int(reward == 1.0), "cumulative_successes": successes,
            "epsilon": float(epsilon(episode)), "lam": lam if uses_box else float("nan"),
            **dict(zip(STEP_MEANS, sums[:4] / max(updates, 1) if updates else [np.nan] * 4)),
            "weight": sums[4] / updates if updates else np.nan, "beta": beta,
        })
        if many_goals:  # which goal the episode had, and the real part's goals
            names = task.goals
            episode_goal = names[int(goal_ids(goal, goal_set))]
            rows[-1].update(zip(goal_columns(names), (episode_goal, *sums[5:] / max(updates, 1))))
        if uses_box:
            lam = float(schedule.next(np.array([lam]), np.array([episode + 1]))[0])
    env.close()
    columns = COLUMNS + (PRIORITISED_COLUMNS if prioritised else []) + goal_columns(task.goals)
    return ReferenceRun(pd.DataFrame(rows, columns=columns), q_network, actions, losses)
