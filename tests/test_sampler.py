"""The samplers and schedules against the paper's OYMB box (docs/design.md, "The OYMB box")."""

import numpy as np
import pytest
from conftest import make_memory, rows
from hypothesis import given, settings
from hypothesis import strategies as st

from oymb.core.buffer import HER, REAL
from oymb.core.sampler import draw
from oymb.core.samplers.her import UniformSampler
from oymb.core.samplers.oymb import OYMBSampler
from oymb.core.schedules import FIGURE1_SCHEDULE, EpsilonSchedule, ManualSchedule, MultiplicativeSchedule
from oymb.training.config import TrainConfig


def filled(env, real: int, her: int, zeros: int):
    memory = make_memory(env, capacity=max(300, real + her + zeros))
    if real + zeros:
        memory.insert(REAL, np.zeros(real + zeros, np.int64), *rows(real + zeros, [1] * real + [0] * zeros))
    if her:
        memory.insert(HER, np.zeros(her, np.int64), *rows(her, [1] * her))
    return memory


@settings(max_examples=200, deadline=None)
@given(
    real=st.integers(0, 80), her=st.integers(0, 80), zeros=st.integers(1, 200),
    lam=st.floats(0, 1), batch=st.integers(1, 256), seed=st.integers(0, 2**32 - 1),
)
def test_oymb_composition_is_the_papers_box(robo_env, real, her, zeros, lam, batch, seed):
    memory = filled(robo_env, real, her, zeros)
    uniforms = np.random.default_rng(seed).random((1, batch))
    d = draw(memory, np.array([lam]), uniforms)
    n = round(batch * lam)  # Python's round, like the box's round(B lambda)
    n_real = min(n, real)
    n_her = n - n_real if her > 0 else 0  # documented: an empty HER pool gives way to uniform
    assert (d.real[0], d.relabelled[0], d.rest[0]) == (n_real, n_her, batch - n_real - n_her)
    idx = d.indices[0]
    assert ((0 <= idx) & (idx < memory.size[0])).all()
    assert set(idx[:n_real]) <= set(memory.real_indices[0].tolist())
    assert set(idx[n_real : n_real + n_her]) <= set(memory.her_indices[0].tolist())
    # the guaranteed part really has non-zero rewards
    assert (memory.gather(d.indices).reward[0, : n_real + n_her] == 1).all()


@settings(max_examples=60, deadline=None)
@given(
    ops=st.lists(st.tuples(st.sampled_from([REAL, HER]), st.integers(1, 60), st.floats(0, 1),
                           st.floats(0, 1)), min_size=1, max_size=30),
)
def test_draws_after_ring_overwrites_are_never_stale(robo_env, ops):
    memory = make_memory(robo_env, capacity=300)
    rng = np.random.default_rng(1)
    for kind, n, share, lam in ops:
        rewards = (rng.random(n) < share).astype(np.float32)
        slots = memory.insert(kind, np.zeros(n, np.int64), *rows(n, rewards))
        memory.obs[0, slots, 1] = kind  # tag each slot with the pool kind that wrote it
        d = draw(memory, np.array([lam]), rng.random((1, 64)))
        batch = memory.gather(d.indices)
        k, h = d.real[0], d.relabelled[0]
        assert (d.indices < memory.size[0]).all()
        assert (batch.reward[0, : k + h] == 1).all()
        assert (batch.obs[0, :k, 1] == REAL).all() and (batch.obs[0, k : k + h, 1] == HER).all()


def test_her_agents_sample_uniformly_and_have_no_lambda(robo_env):
    memory = filled(robo_env, 5, 5, 50)
    u = np.random.default_rng(0).random((1, 64))
    sampler = UniformSampler(TrainConfig("robo-easy").resolve(), np.arange(1))
    d = sampler.sample(memory, u, np.arange(1))
    assert np.array_equal(d.indices, draw(memory, np.zeros(1), u).indices)
    assert (d.real[0], d.relabelled[0], d.rest[0]) == (0, 0, 64) and d.weights is None
    assert np.array_equal(d.indices[0], np.floor(u[0] * 60).astype(int))
    sampler.end_episode(0, 1)
    assert np.isnan(sampler.facts(0)["lam"])


def test_rows_drawn_from_chosen_agents_match_each_agents_own_draw(robo_env):
    memory = make_memory(robo_env, n_agents=3, capacity=300)
    for agent, (real, her, zeros) in enumerate([(4, 0, 30), (0, 6, 40), (9, 9, 9)]):
        memory.insert(REAL, np.full(real + zeros, agent), *rows(real + zeros, [1] * real + [0] * zeros))
        memory.insert(HER, np.full(her, agent), *rows(her, [1] * her))
    lam, u = np.array([0.3, 0.5, 0.7]), np.random.default_rng(0).random((3, 64))
    every = draw(memory, lam, u)
    picked = draw(memory, lam[[2, 0, 2]], u[[2, 0, 2]], agents=np.array([2, 0, 2]))
    assert np.array_equal(picked.indices, every.indices[[2, 0, 2]])
    assert np.array_equal(picked.real, every.real[[2, 0, 2]])
    assert np.array_equal(picked.relabelled, every.relabelled[[2, 0, 2]])


def test_empty_real_pool_takes_all_guaranteed_draws_from_her(robo_env):
    memory = filled(robo_env, 0, 3, 20)
    d = draw(memory, np.array([0.25]), np.random.default_rng(0).random((1, 64)))
    assert (d.real[0], d.relabelled[0], d.rest[0]) == (0, 16, 48)


def test_multiplicative_schedule_decays_to_the_floor():
    s = MultiplicativeSchedule(0.65, 0.996, 0.01)
    lam, seen = np.array([s.initial()]), []
    for episode in range(1, 1200):
        lam = s.next(lam, np.array([episode]))
        seen.append(lam[0])
    assert seen[0] == pytest.approx(0.65 * 0.996)
    assert all(a >= b for a, b in zip(seen, seen[1:]))
    assert min(seen) == 0.01 and seen[-1] == 0.01
    assert seen[998] == pytest.approx(0.65 * 0.996**999, rel=1e-9)  # before the floor


def test_multiplicative_schedule_grows_to_the_cap_and_delta_one_keeps_lambda():
    s = MultiplicativeSchedule(0.1, 1.5, 0.5)
    lam = np.array([0.1])
    for e in range(10):
        lam = s.next(lam, np.array([e]))
    assert lam[0] == 0.5
    keep = MultiplicativeSchedule(0.25, 1.0, 0.25)
    assert keep.next(np.array([0.25]), np.array([3]))[0] == 0.25


@pytest.mark.parametrize("lam,delta,limit,match", [
    (1.5, 0.9, 0.1, "lam must lie in"), (0.5, 0.9, -0.1, "lam_limit must lie in"),
    (0.5, 0.0, 0.1, "delta must be > 0"), (0.5, 0.9, 0.6, "wrong side"), (0.5, 1.1, 0.4, "wrong side"),
])
def test_bad_schedules_are_refused(lam, delta, limit, match):
    with pytest.raises(ValueError, match=match):
        MultiplicativeSchedule(lam, delta, limit)


def test_figure1_manual_schedule():
    s = FIGURE1_SCHEDULE
    assert s.initial() == 0.04
    assert s.value(np.arange(100)).tolist() == [0.04] * 25 + [0.025] * 25 + [0.055] * 50
    sampler = OYMBSampler(TrainConfig("lunarlander").resolve(), np.arange(2), schedule=s)
    sampler.end_episode(0, 25)
    sampler.end_episode(1, 50)
    assert [sampler.facts(a)["lam"] for a in (0, 1)] == [0.025, 0.055]
    with pytest.raises(ValueError, match="starts"):
        ManualSchedule((1, 5), (0.1, 0.2))


def test_epsilon_horizon_anneals_over_its_fraction_of_the_run_then_stays():
    whole = EpsilonSchedule(1.0, 0.01, 250)
    assert whole(np.array([0, 249])).tolist() == pytest.approx([1.0, 0.01])
    fifth = EpsilonSchedule(1.0, 0.01, 250, horizon=0.2)
    assert fifth.annealing_episodes == 50
    values = fifth(np.arange(250))
    assert values[0] == 1.0 and values[49] == pytest.approx(0.01) and (values[49:] == values[49]).all()
    assert (np.diff(values[:50]) < 0).all()
    with pytest.raises(ValueError, match="epsilon_horizon must lie in"):
        EpsilonSchedule(1.0, 0.01, 250, horizon=0.0)
