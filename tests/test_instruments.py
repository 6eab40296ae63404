"""The instruments (oymb/training/instruments.py, the SB3 runner's diagnostics): known cases, the
results unchanged by them, and the crossing tasks (BitFlipping in lockstep, Robo in SB3)."""

import numpy as np
import pytest
from stable_baselines3.common.envs import BitFlippingEnv

from oymb.core.buffer import HER, REAL
from oymb.core.sampler import Draw
from oymb.envs.tasks import make_goal_env
from oymb.experiments.jobs import RUNNERS
from oymb.experiments.result_files import csv_bytes
from oymb.training.config import TrainConfig
from oymb.training.instruments import BatchDiagnostics
from oymb.training.trainer import LockstepTrainer


class Memory:  # what BatchDiagnostics reads of a memory at an episode's end
    count = {REAL: np.array([5]), HER: np.array([7])}
    size = np.array([100])


def test_one_tuple_drawn_again_and_again_reports_exactly_that_reuse():
    diagnostics = BatchDiagnostics([("oymb", 0)], episode_length=10, batch=8, gamma=0.9)
    for _ in range(10):  # the real part is slot 3 four times, the relabelled part slot 9 twice
        indices = np.array([[3, 3, 3, 3, 9, 9, 20, 21]])
        diagnostics.updated(np.array([0]), indices, np.array([4]), np.array([2]),
                            np.array([[1, 1, 1, 1, 2, 2, 4, 4]], np.float32))
    diagnostics.finish(0, 0, Memory(), None)
    row = diagnostics.frame().iloc[0]
    assert (row.real_reuse_mean, row.real_reuse_max) == (40, 40)
    assert (row.relabelled_reuse_mean, row.relabelled_reuse_max) == (20, 20)
    assert row.distinct_share == 4 / 8 and row.updates == 10
    assert (row.td_real, row.td_relabelled, row.td_rest) == (1, 2, 4)
    assert (row.real_pool, row.relabelled_pool, row.memory_size) == (5, 7, 100)


def test_uniform_draws_give_the_expected_distinct_share():
    n, batch, updates = 500, 64, 200
    rng = np.random.default_rng(0)
    diagnostics = BatchDiagnostics([("her", 0)], episode_length=updates, batch=batch, gamma=0.9)
    for _ in range(updates):
        diagnostics.updated(np.array([0]), rng.integers(0, n, (1, batch)), np.array([0]), np.array([0]),
                            np.zeros((1, batch), np.float32))
    diagnostics.finish(0, 0, Memory(), None)
    expected = n * (1 - (1 - 1 / n) ** batch) / batch  # distinct slots among 64 uniform draws of 500
    assert abs(diagnostics.frame().distinct_share[0] - expected) < 0.005


def test_over_estimation_is_the_start_value_against_the_discounted_return():
    diagnostics = BatchDiagnostics([("her", 0)], episode_length=5, batch=1, gamma=0.5)
    diagnostics.started(np.array([0]), np.array([[0.2, 3.0]]))
    for reward in (0.0, 0.0, 1.0):
        diagnostics.rewarded(np.array([0]), np.array([reward]))
    diagnostics.finish(0, 0, Memory(), (0.5, 0.25))
    row = diagnostics.frame().iloc[0]
    assert (row.q_start, row.discounted_return) == (3.0, 0.25)  # 0.5^2 x 1
    assert (row.eval_success, row.eval_return) == (0.5, 0.25)
    assert np.isnan(row.real_reuse_mean) and np.isnan(row.td_real)  # no update: nothing drawn


def test_the_results_are_the_same_bytes_with_evaluation_and_diagnostics_on_or_off(monkeypatch):
    config = TrainConfig("robo-medium", runs=2, episodes=6, variants=("her", "oymb"))
    plain = LockstepTrainer(config)
    rows = csv_bytes(plain.run())
    evaluated = LockstepTrainer(TrainConfig("robo-medium", runs=2, episodes=6, eval_every=2, eval_episodes=2))
    assert csv_bytes(evaluated.run()) == rows
    frame = evaluated.diagnostics_frame()
    assert frame.eval_success.notna().sum() == 2 * 2 * 3  # after episodes 2, 4 and 6 of every agent
    off = LockstepTrainer(config)
    for hook in ("started", "updated", "rewarded", "finish"):
        monkeypatch.setattr(off.diagnostics, hook, lambda *args: None)
    assert csv_bytes(off.run()) == rows
    assert len(plain.diagnostics_frame()) == len(plain.results())


def test_lockstep_bitflipping_is_sb3s_bitflipping_env_step_for_step():
    ours, theirs = make_goal_env("bitflip-8"), BitFlippingEnv(n_bits=8, continuous=False, max_steps=8)
    rng = np.random.default_rng(1)
    for episode in range(30):
        obs, _ = ours.reset(seed=episode)
        theirs.reset(seed=episode)
        theirs.state = obs["observation"].astype(theirs.state.dtype).copy()  # the same start
        for _ in range(8):
            action = int(rng.integers(8))
            mine, reward, done, truncated, info = ours.step(action)
            their, their_reward, their_done, their_truncated, their_info = theirs.step(action)
            assert np.array_equal(mine["observation"], their["observation"])
            assert np.array_equal(mine["desired_goal"], their["desired_goal"])
            assert reward == their_reward + 1 and done == their_done  # 0/1 against SB3's -1/0
            assert info["is_success"] == their_info["is_success"]
            assert truncated == their_truncated
            if done or truncated:
                break


def test_both_relabelling_rules_coincide_on_bitflipping():
    rows = {rule: csv_bytes(LockstepTrainer(TrainConfig("bitflip-8", runs=2, episodes=40,
                                                         her_success=rule)).run())
            for rule in ("equal", "task")}
    assert rows["equal"] == rows["task"]


@pytest.mark.parametrize("variant", ["her", "oymb"])
def test_a_robo_cell_trains_in_stable_baselines3_and_evaluation_leaves_its_rows(variant):
    runner = RUNNERS["sb3"]
    spec = {"algo": "DQN", "env": "oymb/RoboHard-v0", "timesteps": 1200, "variants": [variant],
            "her_strategy": "final", "algo_kwargs": {"learning_starts": 400}}
    rows, _, _ = runner.train(runner.from_spec(dict(spec)))
    with_evaluation = {**spec, "eval_every": 600, "eval_episodes": 2}
    evaluated, _, diagnostics = runner.train(runner.from_spec(with_evaluation))
    assert len(rows) and csv_bytes(rows) == csv_bytes(evaluated)
    assert diagnostics.eval_success.notna().sum() == 2 and diagnostics.td_rest.notna().all()


def test_a_draw_reports_its_parts_in_the_words_of_both_runners():
    assert Draw._fields[:4] == ("indices", "real", "relabelled", "rest")
