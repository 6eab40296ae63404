"""The tasks as goal envs (docs/design.md, "Goals")."""

from typing import NamedTuple

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.box2d.lunar_lander import heuristic

from oymb.envs import robo
from oymb.envs.goal_envs import IntDiscrete
from oymb.envs.tasks import TASKS, make_goal_env
from oymb.training.env_group import EnvRandom


@pytest.mark.parametrize("name", TASKS)
def test_goal_env_resets_steps_and_computes_batched_rewards(name):
    env = make_goal_env(name)
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    assert env.observation_space.contains(obs)
    achieved = []
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert reward in (0.0, 1.0)
        assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        achieved.append(obs["achieved_goal"])
        if terminated or truncated:
            break
    achieved = np.stack(achieved)
    batched = env.compute_reward(achieved, np.repeat(obs["desired_goal"][None], len(achieved), 0), {})
    assert batched.shape == (len(achieved),)
    # every achieved goal meets itself as a goal: relabelling always yields a success
    assert (env.compute_reward(achieved, achieved, {}) == 1.0).all()


@pytest.mark.parametrize("name", TASKS)
def test_time_limit_is_the_task_episode_length(name):
    env = make_goal_env(name)
    assert env.spec.max_episode_steps == TASKS[name].episode_length


def test_robo_goal_is_the_cell_and_distance_is_recomputed_for_another_goal():
    env = make_goal_env("robo-hard")
    obs, _ = env.reset(seed=0)
    assert np.array_equal(obs["achieved_goal"], robo.START)
    assert np.array_equal(obs["desired_goal"], robo.GOALS["hard"])
    other = np.array([1.0, 7.0], np.float32)
    moved = env.observation_for_goal(obs["observation"], obs["achieved_goal"], other)
    assert moved[0] == pytest.approx(6.0)
    assert moved[1] == obs["observation"][1]  # the LIDAR does not depend on the goal


def test_mountaincar_success_is_position_at_least_goal():
    env = make_goal_env("mountaincar")
    r = env.compute_reward(np.array([[0.49], [0.5], [0.6]]), np.array([[0.5]] * 3), {})
    assert r.tolist() == [0.0, 1.0, 1.0]


class Step(NamedTuple):
    computed: float
    """The goal env's compute_reward under the real goal (checked equal to its reward)."""
    terminated: bool
    ended: bool
    raw: np.ndarray
    """The plain LunarLander-v3's observation (checked equal to the goal env's)."""
    raw_terminated: bool
    lander: gym.Env
    """The plain lander, unwrapped, after the step."""


def side_by_side(name: str, policy: str, seeds: range):
    """Play task ``name`` and a plain LunarLander-v3 on the same seeds and actions: each step."""
    goal_env, plain = make_goal_env(name), gym.make("LunarLander-v3")
    rng = np.random.default_rng(0)
    for seed in seeds:
        obs, _ = goal_env.reset(seed=seed)
        raw, _ = plain.reset(seed=seed)
        while True:
            action = heuristic(plain.unwrapped, raw) if policy == "heuristic" else rng.integers(4)
            obs, reward, terminated, truncated, info = goal_env.step(action)
            raw, _, raw_terminated, _, _ = plain.step(action)
            assert np.array_equal(obs["observation"], raw)
            computed = goal_env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
            assert computed == reward
            ended = terminated or truncated
            yield Step(float(computed), terminated, ended, raw, raw_terminated, plain.unwrapped)
            if ended:
                break


def lander_episodes(policy: str, seeds: range):
    """(compute_reward at the last step, the real landing outcome) per episode: at rest (not
    awake), not crashed, between the flags, read off the plain lander."""
    pairs = []
    for step in side_by_side("lunarlander", policy, seeds):
        if step.ended:
            landed = step.raw_terminated and not step.lander.game_over and not step.lander.lander.awake
            pairs.append((step.computed == 1.0, bool(landed and abs(step.raw[0]) <= 0.2)))
    return pairs


def test_lunarlander_reward_agrees_with_the_real_landing_for_the_heuristic():
    pairs = lander_episodes("heuristic", range(30))
    assert all(c == r for c, r in pairs)
    assert sum(r for _, r in pairs) >= 20  # the heuristic mostly lands on the pad


def test_lunarlander_reward_agrees_with_the_real_landing_for_random_play():
    pairs = lander_episodes("random", range(30))
    assert all(c == r for c, r in pairs)
    assert not any(r for _, r in pairs)  # random play crashes


def test_env_random_is_default_rngs_stream():
    def calls(rng):  # the calls gymnasium's environments make, interleaved
        return [rng.uniform(-1.0, 1.0), rng.uniform(0, 3, size=4).tolist(), rng.uniform(low=-0.6, high=-0.4),
                int(rng.integers(-9999, 9999)), rng.uniform(np.float64(1), 2.0), rng.random()]

    ours, numpy = EnvRandom(7), np.random.default_rng(7)
    assert [calls(ours) for _ in range(50)] == [calls(numpy) for _ in range(50)]
    assert ours.bit_generator.state == numpy.bit_generator.state
    for low, high in ((1.0, 0.0), (-1.7e308, 1.7e308)):  # bounds numpy refuses
        with pytest.raises((ValueError, OverflowError)):
            ours.uniform(low, high)


def test_int_discrete_accepts_exactly_what_discrete_accepts():
    for space in (gym.spaces.Discrete(4), gym.spaces.Discrete(3, start=-1)):
        fast = IntDiscrete(space)
        for x in (-2, -1, 0, 2, 3, 4, np.int64(2), np.int64(7), 1.0, True, "1"):
            assert fast.contains(x) == space.contains(x), x


def touchdown_steps(name: str, policy: str, seeds: range):
    """Per step: (compute_reward under the real goal, the definition read off the plain lander);
    a step meeting the definition ends the episode."""
    steps = []
    for step in side_by_side(name, policy, seeds):
        down = all(leg.ground_contact for leg in step.lander.legs)
        if name == "lunarlander-gentle":
            vx, vy, angle = step.raw[2], step.raw[3], step.raw[4]
            down = down and np.hypot(vx, vy) < 0.2 and abs(angle) < 0.2
        real = down and abs(step.raw[0]) <= 0.2 and abs(step.raw[1]) <= 0.2
        steps.append((step.computed == 1.0, bool(real)))
        assert step.terminated == (step.raw_terminated or real)  # success ends the episode
    return steps


@pytest.mark.parametrize("name", ["lunarlander-touchdown", "lunarlander-gentle"])
@pytest.mark.parametrize("policy,least", [("heuristic", 10), ("random", 1)])
def test_touchdown_rewards_agree_with_the_plain_lander(name, policy, least):
    steps = touchdown_steps(name, policy, range(40))
    assert all(c == r for c, r in steps)
    assert sum(r for _, r in steps) >= least  # the definitions are met, not vacuously agreed
