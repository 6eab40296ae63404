"""robo-multi (a goal drawn per episode) and oymb-goals (OYMB's real share split across the
goals): docs/design.md, "Multiple goals"."""

import numpy as np
import pandas as pd
import pytest
from conftest import make_memory, resumed_after_a_kill, rows

from oymb import make_goal_env
from oymb.core.buffer import REAL
from oymb.core.sampler import draw
from oymb.envs.goal_envs import goal_ids
from oymb.envs.robo import FORWARD, GOALS
from oymb.experiments.result_files import csv_bytes
from oymb.training.config import TrainConfig
from oymb.training.episodes import COLUMNS
from oymb.training.trainer import LockstepTrainer

GOAL_SET = np.array([GOALS[g] for g in ("easy", "medium", "hard")], np.float32)


def episode_goals(seed: int, n: int) -> list[str]:
    """The goals of n episodes of one robo-multi env seeded once."""
    env, goals = make_goal_env("robo-multi"), []
    env.reset(seed=seed)
    for _ in range(n):
        env.reset()
        goals.append(env.unwrapped.goal_name)
    return goals


def test_robo_multi_draws_each_goal_a_third_of_the_time_from_its_own_stream():
    n = 3000
    drawn = episode_goals(0, n)
    counts = pd.Series(drawn).value_counts()
    assert set(counts.index) == {"easy", "medium", "hard"}
    # binomial(n, 1/3): each count within 5 standard deviations (about 129) of n/3
    assert (abs(counts - n / 3) < 5 * np.sqrt(n * (1 / 3) * (2 / 3))).all()
    assert episode_goals(0, 50) == drawn[:50]  # deterministic under a seed
    assert episode_goals(1, 50) != drawn[:50]


def test_the_observation_carries_the_episodes_goal():
    env = make_goal_env("robo-multi")
    seen = set()
    obs, _ = env.reset(seed=1)
    for _ in range(30):
        name = env.unwrapped.goal_name
        goal = np.array(GOALS[name], np.float32)
        np.testing.assert_array_equal(obs["desired_goal"], goal)
        np.testing.assert_array_equal(env.desired, goal)
        assert obs["observation"][0] == pytest.approx(np.hypot(*(np.array([1, 1]) - goal)))  # from the start
        seen.add(name)
        obs, _ = env.reset()
    assert seen == {"easy", "medium", "hard"}


def test_success_only_at_the_episodes_own_goal():
    env = make_goal_env("robo-multi")
    outcomes = {}
    env.reset(seed=2)
    while len(outcomes) < 3:
        env.reset()
        name = env.unwrapped.goal_name
        for _ in range(6):  # east along the top corridor: onto the easy goal's cell (1, 7)
            obs, reward, terminated, _, info = env.step(FORWARD)
        np.testing.assert_array_equal(obs["achieved_goal"], GOALS["easy"])
        outcomes[name] = (reward, terminated, info["is_success"])
    assert outcomes["easy"] == (1.0, True, True)
    assert outcomes["medium"] == outcomes["hard"] == (0.0, False, False)


def test_a_single_goal_task_has_one_goal_and_keeps_its_columns():
    for task in ("robo-hard", "mountaincar", "lunarlander-gentle"):
        assert len(make_goal_env(task).goal_set()) == 1
    np.testing.assert_array_equal(make_goal_env("robo-multi").goal_set(), GOAL_SET)
    frame = LockstepTrainer(TrainConfig("robo-hard", runs=1, episodes=1)).run()
    assert list(frame.columns) == COLUMNS


def memory_with_real_successes(per_goal: dict[str, int]):
    """One agent's memory holding ``per_goal[g]`` real successes of goal g, interleaved."""
    memory = make_memory(make_goal_env("robo-multi"), capacity=2000)
    goals = [g for i in range(max(per_goal.values())) for g in per_goal if i < per_goal[g]]
    obs, _, action, reward, next_obs, terminated = rows(len(goals), np.ones(len(goals)))
    goal = np.array([GOALS[g] for g in goals], np.float32)
    memory.insert(REAL, np.zeros(len(goals), np.int64), obs, goal, action, reward, next_obs, terminated)
    filler = rows(500, np.zeros(500))
    memory.insert(REAL, np.zeros(500, np.int64), *filler)
    return memory


def real_goals(memory, drawn) -> np.ndarray:
    return goal_ids(memory.goal[0, drawn.indices[0, : drawn.real[0]]], GOAL_SET)


@pytest.mark.parametrize("per_goal,lam,expected", [
    ({"easy": 200, "hard": 3}, 0.25, [8, 0, 8]),
    ({"hard": 3, "easy": 200}, 0.25, [8, 0, 8]),  # the task's order, not the pool's
    ({"easy": 40, "medium": 2, "hard": 1}, 0.25, [6, 5, 5]),  # remainder to the first goals
    ({"easy": 40, "medium": 1}, 15 / 64, [8, 7, 0]),
    ({"easy": 5, "hard": 40}, 0.5, [16, 0, 16]),
])
def test_the_real_share_splits_equally_across_goals_whatever_the_pool_sizes(per_goal, lam, expected):
    memory = memory_with_real_successes(per_goal)
    counts = []
    for seed in range(20):
        u = np.random.default_rng(seed).random((1, 64))
        drawn = draw(memory, np.array([lam]), u, goal_set=GOAL_SET)
        assert drawn.real[0] == sum(expected)
        counts.append(np.bincount(real_goals(memory, drawn), minlength=3))
    assert (np.array(counts) == expected).all()


def test_with_one_goals_real_successes_the_split_draw_is_the_pooled_one():
    memory = memory_with_real_successes({"medium": 7})
    for seed in range(20):
        u = np.random.default_rng(seed).random((1, 64))
        pooled = draw(memory, np.array([0.25]), u)
        split = draw(memory, np.array([0.25]), u, goal_set=GOAL_SET)
        assert np.array_equal(pooled.indices, split.indices)


def test_on_a_single_goal_task_oymb_goals_trains_exactly_as_oymb():
    config = TrainConfig("robo-easy", runs=2, episodes=12, variants=("oymb", "oymb-goals"))
    frame = LockstepTrainer(config).run()
    assert frame.success.sum() > 0  # real successes in the pool: the split had something to split
    ours = frame[frame.variant == "oymb-goals"].drop(columns="variant").reset_index(drop=True)
    theirs = frame[frame.variant == "oymb"].drop(columns="variant").reset_index(drop=True)
    pd.testing.assert_frame_equal(ours, theirs)


def test_robo_multi_rows_record_each_episodes_goal_and_the_real_parts_goals():
    config = TrainConfig("robo-multi", runs=2, episodes=10, variants=("oymb", "oymb-goals"))
    frame = LockstepTrainer(config).run()  # run 0 meets all three goals, medium or hard among its successes
    assert list(frame.columns) == [*COLUMNS, "goal", "real_fraction_easy", "real_fraction_medium",
                                   "real_fraction_hard"]
    assert set(frame.goal) == {"easy", "medium", "hard"}
    parts = frame[["real_fraction_easy", "real_fraction_medium", "real_fraction_hard"]].sum(axis=1)
    np.testing.assert_allclose(parts, frame.real_fraction, atol=1e-9)
    # a success is the episode's own goal reached: ended before the time limit
    assert (frame.success == 1).any() and (frame[frame.success == 1].steps < 300).all()
    split = frame[frame.variant == "oymb-goals"]
    assert (split.real_fraction_medium + split.real_fraction_hard).sum() > 0


def test_a_robo_multi_job_resumed_from_its_checkpoint_chain_gives_the_same_rows(tmp_path):
    config = TrainConfig("robo-multi", runs=2, episodes=8, capacity=1800,
                         variants=("her", "oymb-goals"))
    whole = csv_bytes(LockstepTrainer(config).run())
    resumed = resumed_after_a_kill(config, tmp_path, saves=(3, 9, 14), lost_steps=150)
    assert csv_bytes(resumed.run()) == whole
