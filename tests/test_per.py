"""Prioritised replay (docs/design.md, "Prioritised replay"): the sum trees, the draws and
their weights, priorities entering and leaving with their slots, and resume."""

import numpy as np
import pytest
from conftest import make_memory, resumed_after_a_kill, rows
from scipy import stats

from oymb.core.buffer import HER, REAL
from oymb.core.samplers.oymb_per import OYMBPrioritisedSampler
from oymb.core.samplers.per import PrioritisedSampler, SumTrees
from oymb.experiments.result_files import csv_bytes
from oymb.training.config import TrainConfig
from oymb.training.trainer import LockstepTrainer


def filled(env, n: int, capacity=None):
    """A one-agent memory holding ``n`` zero-reward tuples."""
    memory = make_memory(env, capacity=capacity)
    memory.insert(REAL, np.zeros(n, np.int64), *rows(n, [0] * n))
    return memory


def sampler_for(cls=PrioritisedSampler, episodes=10, **settings):
    config = TrainConfig("robo-easy", episodes=episodes, **settings).resolve()
    return cls(config, np.arange(1))


def test_sum_tree_draws_follow_the_priorities():
    priorities = np.array([1.0, 2.0, 3.0, 4.0, 0.5, 0.0, 6.0])
    trees = SumTrees(2, len(priorities))
    trees.set(np.zeros(7, np.int64), np.arange(7), priorities)
    trees.set(np.ones(7, np.int64), np.arange(7), priorities[::-1])  # the other tree is independent
    assert trees.total(np.array([0, 1])).tolist() == [priorities.sum()] * 2
    u = np.random.default_rng(0).random((1, 50_000))
    drawn = trees.find(np.array([0]), u * priorities.sum())[0]
    counts = np.bincount(drawn, minlength=7)
    assert counts[5] == 0  # a zero priority is never drawn
    keep = priorities > 0
    expected = priorities[keep] / priorities.sum() * len(drawn)
    assert stats.chisquare(counts[keep], expected).pvalue > 1e-3


def test_rebuilt_trees_hold_the_same_sums():
    rng = np.random.default_rng(1)
    trees = SumTrees(3, 100)
    for _ in range(20):
        trees.set(rng.integers(3, size=30), rng.integers(100, size=30), rng.random(30))
    rebuilt = SumTrees(3, 100)
    rebuilt.load_leaves(trees.leaf_values(100))
    assert np.array_equal(rebuilt.tree, trees.tree)


def test_new_tuples_enter_at_the_largest_priority_and_weights_follow_the_formula(robo_env):
    memory = filled(robo_env, 10)
    sampler = sampler_for(per_alpha=0.5, per_beta=0.4)
    u = np.random.default_rng(2).random((1, 64))
    first = sampler.sample(memory, u, np.arange(1))
    assert np.allclose(sampler.trees.get(0, np.arange(10)), 1.0)  # every slot at the initial maximum
    assert np.allclose(first.weights, 1.0)  # equal priorities: equal weights
    td = np.zeros((1, 64))
    td[0, :] = np.where(first.indices[0] == first.indices[0, 0], 15.0, 0.0)
    sampler.update_priorities(np.arange(1), first.indices, td)
    slot = first.indices[0, 0]
    assert sampler.max_priority[0] == pytest.approx((15.0 + 1e-6) ** 0.5)
    memory.insert(REAL, np.zeros(2, np.int64), *rows(2, [0, 0]))
    drawn = sampler.sample(memory, u, np.arange(1))
    leaves = sampler.trees.get(0, np.arange(12))
    assert leaves[10] == leaves[11] == sampler.max_priority[0] == leaves[slot]
    probability = leaves[drawn.indices[0]] / leaves.sum()
    weights = (12 * probability) ** -0.4
    np.testing.assert_allclose(drawn.weights[0], weights / weights.max(), rtol=1e-6)


def test_a_priority_update_changes_later_draws(robo_env):
    memory = filled(robo_env, 20)
    sampler = sampler_for()
    u = np.random.default_rng(3).random((1, 4000))
    before = sampler.sample(memory, u, np.arange(1)).indices[0]
    small = np.full((1, 20), 0.01)
    sampler.update_priorities(np.arange(1), np.arange(20)[None], small)
    sampler.update_priorities(np.arange(1), np.array([[7]]), np.array([[5.0]]))
    after = sampler.sample(memory, u, np.arange(1)).indices[0]
    share = (5.0 ** 0.6) / (5.0 ** 0.6 + 19 * (0.01 + 1e-6) ** 0.6)
    assert (before == 7).mean() < 0.1 and (after == 7).mean() == pytest.approx(share, abs=0.02)


def test_wrap_around_evicts_a_slots_priority_with_it(robo_env):
    memory = filled(robo_env, 300, capacity=300)  # full
    sampler = sampler_for()
    u = np.random.default_rng(4).random((1, 64))
    sampler.sample(memory, u, np.arange(1))
    sampler.update_priorities(np.arange(1), np.arange(300)[None], np.full((1, 300), 1e-3))
    low = sampler.trees.get(0, np.arange(300)).copy()
    memory.insert(REAL, np.zeros(5, np.int64), *rows(5, [0] * 5))  # overwrites slots 0 .. 4
    sampler.sample(memory, u, np.arange(1))
    leaves = sampler.trees.get(0, np.arange(300))
    assert (leaves[:5] == sampler.max_priority[0]).all() and np.array_equal(leaves[5:], low[5:])


def test_oymb_per_keeps_the_guaranteed_share_at_weight_one(robo_env):
    memory = make_memory(robo_env)
    memory.insert(REAL, np.zeros(40, np.int64), *rows(40, [1] * 4 + [0] * 36))
    memory.insert(HER, np.zeros(6, np.int64), *rows(6, [1] * 6))
    sampler = sampler_for(OYMBPrioritisedSampler, lam=0.25, delta=1.0, lam_limit=0.25)
    drawn = sampler.sample(memory, np.random.default_rng(5).random((1, 64)), np.arange(1))
    assert (drawn.real[0], drawn.relabelled[0], drawn.rest[0]) == (4, 12, 48)
    assert (memory.reward[0, drawn.indices[0, :16]] == 1).all()
    assert (drawn.weights[0, :16] == 1).all() and drawn.weights[0, 16:].max() == 1


def test_beta_anneals_from_per_beta_to_one_over_the_run():
    sampler = sampler_for(episodes=5, per_beta=0.2)
    betas = []
    for episode in range(5):
        betas.append(sampler.facts(0)["beta"])
        sampler.end_episode(0, episode + 1)
    np.testing.assert_allclose(betas, [0.2, 0.4, 0.6, 0.8, 1.0])


def test_a_per_job_resumed_from_its_checkpoint_chain_gives_the_same_rows(tmp_path):
    config = TrainConfig("robo-medium", runs=2, episodes=6, capacity=900,
                         variants=("her", "per", "oymb-per"))
    whole = csv_bytes(LockstepTrainer(config).run())
    # three files: a full one, then rows since (until the ring wraps)
    resumed = resumed_after_a_kill(config, tmp_path, saves=(1, 7, 11), lost_steps=200)
    assert csv_bytes(resumed.run()) == whole
    assert set(resumed.results().columns) >= {"weight", "beta"}
