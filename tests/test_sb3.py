"""OYMBReplayBuffer as a drop-in for Stable-Baselines3's HerReplayBuffer: every algorithm and
setting HER works with, the box's composition, its pools' bookkeeping, saving and loading."""

from dataclasses import replace

import numpy as np
import pytest
import torch as th
from hypothesis import given, settings
from hypothesis import strategies as st
from stable_baselines3 import DDPG, DQN, SAC, TD3, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import BitFlippingEnv
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from oymb.integrations.sb3 import REAL_SPLITS, Composition, OYMBReplayBuffer, box

N_BITS = 4
SMALL = dict(policy_kwargs=dict(net_arch=[32]), learning_starts=40, batch_size=16, buffer_size=1000,
             train_freq=1, seed=0)


def bit_flipping(n_envs=1, continuous=False, image=False, vec_env_cls=None):
    return make_vec_env(lambda: BitFlippingEnv(n_bits=N_BITS, continuous=continuous, image_obs_space=image,
                                               max_steps=N_BITS), n_envs, vec_env_cls=vec_env_cls)


GOALS = np.array([[1, 1, 1, 1], [0, 0, 0, 0], [1, 0, 1, 0]])


class MultiGoalBitFlipping(BitFlippingEnv):
    """BitFlippingEnv whose desired goal is one of GOALS, drawn at each reset."""

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed, options=options)
        goal = GOALS[self._obs_space.np_random.integers(len(GOALS))]
        self.desired_goal = goal.astype(self.desired_goal.dtype)
        return self._get_obs(), {}


def model(algo, env, **buffer_kwargs):
    kwargs = {**SMALL, "policy_kwargs": dict(SMALL["policy_kwargs"])}
    if algo is DQN:
        kwargs["exploration_fraction"] = 0.5
    return algo("MultiInputPolicy", env, replay_buffer_class=OYMBReplayBuffer,
                replay_buffer_kwargs=dict(lam=0.25, **buffer_kwargs), **kwargs)


@pytest.mark.parametrize("image", [False, True], ids=["vector", "image"])
@pytest.mark.parametrize("algo", [DQN, SAC, TD3, DDPG], ids=lambda a: a.__name__)
def test_trains_with_every_sb3_algorithm_that_takes_her(algo, image):
    env = bit_flipping(continuous=algo is not DQN, image=image)
    trained = model(algo, env, goal_selection_strategy="future")
    trained.learn(60 if image else 200)  # a CNN update is slow: a few of them show it trains
    buffer = trained.replay_buffer
    assert isinstance(buffer, OYMBReplayBuffer)
    composition = buffer.last_composition
    assert composition.real + composition.relabelled + composition.rest == SMALL["batch_size"]
    assert composition.relabelled + composition.real == round(SMALL["batch_size"] * 0.25)


@pytest.fixture(scope="module")
def subprocess_envs():
    """Two environments in subprocesses, started once for the strategies that train on them in
    turn (each model seeds and resets them): each subprocess imports torch as it starts."""
    env = bit_flipping(2, vec_env_cls=SubprocVecEnv)
    yield env
    env.close()


@pytest.mark.parametrize("strategy", ["final", "future", "episode"])
@pytest.mark.parametrize("envs", ["one", "two", "two-subprocesses"])
def test_trains_with_each_strategy_and_one_or_two_environments(strategy, envs, request):
    if envs == "two-subprocesses":
        env = request.getfixturevalue("subprocess_envs")
    else:
        env = bit_flipping(1 if envs == "one" else 2)
    try:
        trained = model(DQN, env, goal_selection_strategy=strategy, n_sampled_goal=2)
        trained.learn(200)
        buffer = trained.replay_buffer
        real, relabelled = buffer.pool_sizes()
        assert 0 < real < 64 and relabelled > 0
        buffer.lam = 1.0  # a batch of successes only: the real pool, then relabelled ones
        sample = buffer.sample(64)
        assert buffer.last_composition == Composition(real, 64 - real, 0)
        assert (sample.rewards == 0).all()  # BitFlippingEnv: 0 at the goal, -1 elsewhere
    finally:
        if envs != "two-subprocesses":  # the fixture closes those
            env.close()


def test_lambda_zero_samples_exactly_as_her_replay_buffer():
    env = bit_flipping()
    buffers = []
    for cls, extra in ((HerReplayBuffer, {}), (OYMBReplayBuffer, {"lam": 0.0})):
        buffer = cls(200, env.observation_space, env.action_space, env, goal_selection_strategy="future",
                     **extra)
        fill(buffer, env, steps=120, seed=3)
        buffers.append(buffer)
    for batch in (2, 7, 64):  # HerReplayBuffer itself fails at 1 on BitFlippingEnv
        np.random.seed(batch)
        expected = buffers[0].sample(batch)
        np.random.seed(batch)
        got = buffers[1].sample(batch)
        assert buffers[1].last_composition == Composition(0, 0, batch)
        for field in ("actions", "rewards", "dones"):
            assert th.equal(getattr(expected, field), getattr(got, field))
        for key in expected.observations:
            assert th.equal(expected.observations[key], got.observations[key])
            assert th.equal(expected.next_observations[key], got.next_observations[key])


def fill(buffer, env, steps, seed):
    """Random play into ``buffer``, as SB3's collect_rollouts stores it."""
    rng = np.random.default_rng(seed)
    env.seed(seed)
    obs = env.reset()
    for _ in range(steps):
        action = rng.integers(N_BITS, size=env.num_envs)
        next_obs, reward, done, infos = env.step(action)
        stored_next = {k: v.copy() for k, v in next_obs.items()}
        for i, d in enumerate(done):
            if d:
                for k in stored_next:
                    stored_next[k][i] = infos[i]["terminal_observation"][k]
        buffer.add(obs, stored_next, action, reward, done, infos)
        obs = next_obs


def test_lambda_follows_the_papers_schedule_per_finished_episode():
    env = bit_flipping(2)
    buffer = OYMBReplayBuffer(500, env.observation_space, env.action_space, env, n_envs=2,
                              lam=0.5, delta=0.9, lam_limit=0.2)
    fill(buffer, env, steps=60, seed=0)
    assert buffer.episodes_done > 10
    assert buffer.lam == pytest.approx(max(0.5 * 0.9 ** buffer.episodes_done, 0.2))


def test_bad_settings_are_refused_in_one_line():
    env = bit_flipping()
    with pytest.raises(ValueError, match=r"^lam must lie in \[0, 1\], got 1.5$"):
        OYMBReplayBuffer(100, env.observation_space, env.action_space, env, lam=1.5)
    with pytest.raises(ValueError, match="lam_limit 0.9 is on the wrong side of lam 0.5"):
        OYMBReplayBuffer(100, env.observation_space, env.action_space, env, lam=0.5, delta=0.9, lam_limit=0.9)


def test_pools_drop_overwritten_episodes_when_the_buffer_wraps_around():
    env = bit_flipping(2)
    buffer = OYMBReplayBuffer(30, env.observation_space, env.action_space, env, n_envs=2,
                              goal_selection_strategy="final", lam=0.75)
    fill(buffer, env, steps=200, seed=1)
    assert buffer.full
    for _ in range(20):
        buffer.sample(32)
        for slots, envs, *_ in buffer.last_indices.values():
            assert (buffer.ep_length[slots, envs] > 0).all()
            unfinished = buffer._current_ep_start[envs] <= buffer.pos
            in_running = unfinished & (slots >= buffer._current_ep_start[envs]) & (slots < buffer.pos)
            assert not in_running.any()


def test_the_unfinished_last_episode_is_sampled_only_once_truncated(tmp_path):
    env = bit_flipping()
    trained = model(DQN, env, goal_selection_strategy="final")
    trained.learn(150)
    buffer = trained.replay_buffer
    running = np.arange(buffer._current_ep_start[0], buffer.pos)
    assert len(running) > 0 and (buffer.ep_length[running, 0] == 0).all()
    trained.save_replay_buffer(tmp_path / "buffer")
    trained.load_replay_buffer(tmp_path / "buffer", truncate_last_traj=True)
    truncated = trained.replay_buffer
    assert (truncated.ep_length[running, 0] == len(running)).all()
    assert truncated.relabel_successes[running[-1], 0] == 1  # its last step meets its own final goal


def test_saving_and_loading_keeps_pools_and_lambda(tmp_path):
    env = bit_flipping()
    trained = model(DQN, env, goal_selection_strategy="future", delta=1.01, lam_limit=0.5)
    trained.learn(300)
    before = trained.replay_buffer
    trained.save(tmp_path / "model")
    trained.save_replay_buffer(tmp_path / "buffer")
    loaded = DQN.load(tmp_path / "model", env=env)
    loaded.load_replay_buffer(tmp_path / "buffer", truncate_last_traj=False)
    after = loaded.replay_buffer
    assert isinstance(after, OYMBReplayBuffer) and after.lam == before.lam > 0.25
    assert after.episodes_done == before.episodes_done
    np.testing.assert_array_equal(after.real_success, before.real_success)
    np.testing.assert_array_equal(after.relabel_successes, before.relabel_successes)
    assert after.pool_sizes() == before.pool_sizes()
    loaded.learn(50, reset_num_timesteps=False)


def test_one_box_rule_for_both_runners():
    """OYMBReplayBuffer's make-up and the lockstep samplers' counts are one function, and a
    batch of one buffer is that function's row for one agent."""
    import inspect

    import oymb.core.sampler as lockstep
    from oymb.core.box import guaranteed

    assert "guaranteed(" in inspect.getsource(box) and "guaranteed(" in inspect.getsource(lockstep.box_counts)
    cases = [(0, 0, 0.5, 64), (3, 0, 0.5, 64), (0, 5, 0.25, 32), (100, 100, 0.65, 64), (10, 1, 1.0, 16)]
    real, her, lam = (np.array([c[i] for c in cases]) for i in range(3))
    for batch in (16, 64):
        rows = guaranteed(lam, batch, real, her)
        for i, (r, h, la, _) in enumerate(cases):
            n = round(batch * la)
            expected = (min(n, r), n - min(n, r) if h > 0 else 0)
            assert box(batch, la, r, h) == Composition(*expected, batch - sum(expected))
            assert tuple(int(part[i]) for part in rows) == (*expected, batch - sum(expected))


@settings(max_examples=40, deadline=None)
@given(
    episodes=st.lists(st.tuples(st.integers(1, 6), st.booleans()), min_size=1, max_size=25),
    capacity=st.integers(8, 60),
    lam=st.floats(0, 1),
    batch=st.integers(1, 80),
    strategy=st.sampled_from(["final", "future", "episode"]),
    unfinished=st.integers(0, 5),
)
def test_composition_follows_the_box_and_draws_only_finished_live_episodes(
    episodes, capacity, lam, batch, strategy, unfinished
):
    env = DummyVecEnv([lambda: BitFlippingEnv(n_bits=N_BITS, max_steps=10)])
    buffer = OYMBReplayBuffer(capacity, env.observation_space, env.action_space, env,
                              goal_selection_strategy=strategy, lam=lam)
    goal = np.ones((1, N_BITS))
    for i, (length, reaches) in enumerate(episodes + [(unfinished, False)]):
        state = np.zeros((1, N_BITS))
        for step in range(length):
            last = step == length - 1 and i < len(episodes)  # the extra episode never ends
            nxt = goal.copy() if last and reaches else np.eye(N_BITS)[[step % N_BITS]] * (step + 1) % 2
            success = bool((nxt == goal).all())
            obs = {"observation": state, "achieved_goal": state, "desired_goal": goal}
            next_obs = {"observation": nxt, "achieved_goal": nxt, "desired_goal": goal}
            buffer.add(obs, next_obs, np.array([[0]]), np.array([0.0 if success else -1.0]),
                       np.array([last]), [{"is_success": success}])
            state = nxt
    if not (buffer.ep_length > 0).any():
        return
    real_pool, relabelled_pool = buffer.pool_sizes()
    buffer.sample(batch)
    assert buffer.last_composition == box(batch, lam, real_pool, relabelled_pool)
    n = int(np.rint(batch * lam))
    assert buffer.last_composition.real == min(n, real_pool)
    assert buffer.last_composition.relabelled == (n - min(n, real_pool) if relabelled_pool else 0)
    for slots, envs, *goal_slots in buffer.last_indices.values():
        assert (buffer.ep_length[slots, envs] > 0).all()  # finished and not overwritten
        assert not np.isin(slots, np.arange(buffer._current_ep_start[0], buffer.pos)).any()
        if goal_slots:  # the goal comes from the same episode and is met
            (goal_slots,) = goal_slots
            assert (buffer.ep_start[goal_slots, envs] == buffer.ep_start[slots, envs]).all()
            met = (buffer.next_observations["achieved_goal"][slots, envs]
                   == buffer.next_observations["achieved_goal"][goal_slots, envs]).all(axis=-1)
            assert met.all()
    if "real" in buffer.last_indices:
        slots, envs = buffer.last_indices["real"]
        assert buffer.real_success[slots, envs].all()


def test_dqn_with_oymb_solves_bit_flipping_with_ten_bits():
    """SB3's own check that DQN + HER solves BitFlippingEnv(n_bits=10), with OYMB's buffer."""
    env = make_vec_env(lambda: BitFlippingEnv(n_bits=10, continuous=False), 2)
    trained = DQN("MultiInputPolicy", env, replay_buffer_class=OYMBReplayBuffer,
                  replay_buffer_kwargs=dict(n_sampled_goal=5, goal_selection_strategy="future", lam=0.25),
                  learning_rate=5e-4, train_freq=1, gradient_steps=2, learning_starts=100,
                  exploration_final_eps=0.02, target_update_interval=500, seed=0, batch_size=32,
                  buffer_size=int(1e5))
    trained.learn(total_timesteps=5000)
    assert np.mean(trained.ep_success_buffer) > 0.90


# ---- the kept pools against a scan ----------------------------------------------------------


def scanned_pools(buffer):
    """The pools as the buffer computed them before they were kept: a scan of every slot."""
    valid = buffer.ep_length > 0
    return np.flatnonzero(buffer.real_success & valid), (buffer.relabel_successes * valid).reshape(-1)


def reference_sample(buffer, batch_size):
    """``OYMBReplayBuffer.sample`` as it was when it scanned the buffer on every call (the rest
    from ``HerReplayBuffer.sample`` itself): the batch and the drawn (slot, env) indices."""
    from oymb.integrations.sb3 import concatenate

    real_pool, weights = scanned_pools(buffer)
    relabelled_pool = np.flatnonzero(weights)
    counts = box(batch_size, buffer.lam, len(real_pool), int(weights.sum()))
    shape, parts, indices = buffer.ep_length.shape, [], {}
    if counts.real:
        slots, envs = np.unravel_index(np.random.choice(real_pool, counts.real), shape)
        indices["real"] = (slots, envs)
        parts.append(buffer._get_real_samples(slots, envs))
    if counts.relabelled:
        cumulative = np.cumsum(weights[relabelled_pool])
        picks = np.searchsorted(cumulative, np.random.random(counts.relabelled) * cumulative[-1], "right")
        slots, envs = np.unravel_index(relabelled_pool[picks], shape)
        goal_slots = buffer._successful_goal_slots(slots, envs)
        indices["relabelled"] = (slots, envs, goal_slots)
        parts.append(buffer._get_relabelled_samples(slots, envs, goal_slots, None))
    if counts.rest:
        parts.append(HerReplayBuffer.sample(buffer, counts.rest))
    return concatenate(parts), indices, counts


def assert_samples_as_the_scan(buffer, batch_size, seed):
    np.random.seed(seed)
    expected, indices, counts = reference_sample(buffer, batch_size)
    after_reference = np.random.random()
    np.random.seed(seed)
    got = buffer.sample(batch_size)
    assert np.random.random() == after_reference  # the same random calls
    if buffer.real_split == "per-goal":  # one goal (BitFlippingEnv): the whole real part is its
        counts = replace(counts, real_per_goal=(counts.real,) if buffer.goals else ())
    assert buffer.last_composition == counts
    assert indices.keys() == buffer.last_indices.keys()
    for key, arrays in indices.items():
        for a, b in zip(arrays, buffer.last_indices[key], strict=True):
            np.testing.assert_array_equal(a, b)
    for field in ("actions", "rewards", "dones"):
        assert th.equal(getattr(expected, field), getattr(got, field))
    for key in expected.observations:
        assert th.equal(expected.observations[key], got.observations[key])
        assert th.equal(expected.next_observations[key], got.next_observations[key])


def assert_pools_as_the_scan(buffer):
    real_pool, weights = scanned_pools(buffer)
    assert buffer.pool_sizes() == (len(real_pool), int(weights.sum()))
    rebuilt = OYMBReplayBuffer.__new__(OYMBReplayBuffer)
    state = {k: v for k, v in buffer.__getstate__().items() if k != "_sums"}
    rebuilt.__setstate__(state)  # a buffer pickled before the pools were kept: one full scan
    np.testing.assert_array_equal(buffer._sums.cumulative, rebuilt._sums.cumulative)
    for goal, pool in enumerate(buffer._goal_pools):  # per-goal: each goal's drawable real successes
        np.testing.assert_array_equal(pool, real_pool[buffer.goal_of.reshape(-1)[real_pool] == goal])
    assert sum(buffer.goal_pool_sizes()) == (len(real_pool) if buffer.real_split == "per-goal" else 0)


@pytest.mark.parametrize("real_split", ["pooled", "per-goal"])  # one goal: per-goal draws as pooled
@pytest.mark.parametrize("strategy", ["final", "future", "episode"])
def test_kept_pools_sample_exactly_as_the_scan_across_wrap_around_and_reloads(strategy, real_split):
    import pickle

    env = bit_flipping(2)
    buffer = OYMBReplayBuffer(30, env.observation_space, env.action_space, env, n_envs=2,
                              goal_selection_strategy=strategy, lam=0.5, device="cpu", real_split=real_split)
    rng = np.random.default_rng(0)
    env.seed(0)
    obs = env.reset()
    for step in range(150):  # five times round the buffer, episodes of 1 to 4 steps across its end
        action = rng.integers(N_BITS, size=2)
        next_obs, reward, done, infos = env.step(action)
        stored_next = {k: v.copy() for k, v in next_obs.items()}
        for i in np.flatnonzero(done):
            for k in stored_next:
                stored_next[k][i] = infos[i]["terminal_observation"][k]
        buffer.add(obs, stored_next, action, reward, done, infos)
        obs = next_obs
        assert_pools_as_the_scan(buffer)
        if step % 5 == 4 and (buffer.ep_length > 0).any():
            assert_samples_as_the_scan(buffer, 32, seed=step)
    assert buffer.full
    for truncate in (False, True):  # as save_replay_buffer / load_replay_buffer do
        loaded = pickle.loads(pickle.dumps(buffer))
        loaded.set_env(env)
        if truncate:
            with pytest.warns(UserWarning, match="truncated"):
                loaded.truncate_last_trajectory()
        assert_pools_as_the_scan(loaded)
        for seed in range(3):
            assert_samples_as_the_scan(loaded, 48, seed=seed)
    env.close()


@settings(max_examples=25, deadline=None)
@given(
    episodes=st.lists(st.tuples(st.integers(0, 1), st.integers(1, 6), st.booleans()), min_size=1,
                      max_size=30),
    capacity=st.integers(8, 40),
    lam=st.floats(0, 1),
    batch=st.integers(2, 64),
    strategy=st.sampled_from(["final", "future", "episode"]),
    goals=st.lists(st.sampled_from(range(len(GOALS))), min_size=30, max_size=30),
    real_split=st.sampled_from(["pooled", "per-goal"]),
)
def test_kept_pools_sample_as_the_scan_for_any_episodes_of_two_environments(
    episodes, capacity, lam, batch, strategy, goals, real_split
):
    env = DummyVecEnv([lambda: BitFlippingEnv(n_bits=N_BITS, max_steps=10)] * 2)
    buffer = OYMBReplayBuffer(capacity, env.observation_space, env.action_space, env, n_envs=2,
                              goal_selection_strategy=strategy, lam=lam, device="cpu", real_split=real_split)
    add_episodes(buffer, episodes, GOALS[goals] if real_split == "per-goal" else None)
    assert_pools_as_the_scan(buffer)
    if (buffer.ep_length > 0).any() and real_split == "pooled":
        assert_samples_as_the_scan(buffer, batch, seed=batch)


def add_episodes(buffer, episodes, goals=None):
    """Episodes (env, length, reaches its goal) added step by step, the other environment idle
    in a running episode that never ends; episode i's desired goal is ``goals[i]`` (all ones by
    default) and a reaching episode ends at it."""
    n_envs = buffer.n_envs
    state = np.zeros((n_envs, N_BITS))
    for i, (env_idx, length, reaches) in enumerate(episodes):
        goal = np.ones(N_BITS) if goals is None else np.asarray(goals[i], float)
        for step in range(length):
            last = step == length - 1
            nxt = state.copy()
            nxt[env_idx] = 1 - goal  # one bit short of the goal's complement: never the goal
            nxt[env_idx, step % N_BITS] = goal[step % N_BITS]
            if last and reaches:
                nxt[env_idx] = goal
            desired = np.tile(goal, (n_envs, 1))
            success = [bool((nxt[e] == goal).all()) and e == env_idx for e in range(n_envs)]
            done = np.arange(n_envs) == env_idx
            done &= last
            buffer.add({"observation": state, "achieved_goal": state, "desired_goal": desired},
                       {"observation": nxt, "achieved_goal": nxt, "desired_goal": desired},
                       np.zeros((n_envs, 1)), np.where(success, 0.0, -1.0), done,
                       [{"is_success": s} for s in success])
            state = nxt


# ---- the real share split per goal ----------------------------------------------------------

def equal_split(n, pool_sizes):
    """n split equally across the goals with a nonempty pool, one more each for the first n mod
    (such goals) of them in goal order; 0 for the others."""
    active = [size > 0 for size in pool_sizes]
    each, remainder = divmod(n, sum(active))
    ranks = np.cumsum(active) - 1
    return tuple(int(each + (rank < remainder)) * a for rank, a in zip(ranks, active, strict=True))


def test_a_bad_real_split_is_refused_in_one_line():
    env = bit_flipping()
    with pytest.raises(ValueError, match=r"^real_split must be one of 'pooled', 'per-goal', got 'by-goal'$"):
        OYMBReplayBuffer(100, env.observation_space, env.action_space, env, real_split="by-goal")


def test_per_goal_split_shares_the_real_part_equally_across_goals_in_sb3_training():
    env = make_vec_env(lambda: MultiGoalBitFlipping(n_bits=N_BITS, max_steps=N_BITS), 2)
    trained = model(DQN, env, goal_selection_strategy="future", real_split="per-goal")
    trained.learn(300)
    buffer = trained.replay_buffer
    sizes = buffer.goal_pool_sizes()
    assert len(sizes) == 3 and min(sizes) > 0 and sum(sizes) == buffer.pool_sizes()[0]
    assert sorted(map(tuple, buffer.goals)) == sorted(map(tuple, GOALS))
    buffer.lam = 1.0
    buffer.sample(32)
    composition = buffer.last_composition
    assert composition.real == min(32, sum(sizes)) > 3
    assert composition.real_per_goal == equal_split(composition.real, sizes)
    slots, envs = buffer.last_indices["real"]
    drawn = buffer.next_observations["desired_goal"][slots, envs]
    expected = np.repeat(np.array(buffer.goals), composition.real_per_goal, axis=0)
    np.testing.assert_array_equal(drawn, expected)  # goal after goal, each from its own successes
    assert buffer.real_success[slots, envs].all()
    env.close()


@pytest.mark.parametrize("reaches", [(12, 3, 0), (1, 40, 5), (4, 4, 1)], ids=str)
def test_per_goal_split_is_equal_whatever_the_pools_sizes(reaches):
    env = DummyVecEnv([lambda: MultiGoalBitFlipping(n_bits=N_BITS, max_steps=10)])
    buffer = OYMBReplayBuffer(400, env.observation_space, env.action_space, env,
                              goal_selection_strategy="final", lam=0.5, real_split="per-goal")
    episodes = [(goal, i < n) for goal, n in enumerate(reaches) for i in range(n + 2)]  # and 2 misses each
    np.random.default_rng(0).shuffle(episodes)
    add_episodes(buffer, [(0, 3, reached) for _, reached in episodes], GOALS[[goal for goal, _ in episodes]])
    real = sum(reaches)
    assert buffer.pool_sizes()[0] == real
    assert sorted(buffer.goal_pool_sizes()) == sorted(n for n in reaches if n)
    for batch in (20, 33, 64):
        buffer.sample(batch)
        composition = buffer.last_composition
        assert composition.real == min(round(batch * 0.5), real)
        assert composition.real_per_goal == equal_split(composition.real, buffer.goal_pool_sizes())


def test_per_goal_split_with_one_goal_draws_what_the_pooled_draw_draws():
    env = bit_flipping(2)
    buffers = [OYMBReplayBuffer(60, env.observation_space, env.action_space, env, n_envs=2, lam=0.75,
                                goal_selection_strategy="future", real_split=split) for split in REAL_SPLITS]
    for buffer in buffers:
        fill(buffer, env, steps=100, seed=5)
    assert buffers[1].goal_pool_sizes() == (buffers[0].pool_sizes()[0],)
    for seed in range(3):
        np.random.seed(seed)
        pooled = buffers[0].sample(32)
        np.random.seed(seed)
        per_goal = buffers[1].sample(32)
        assert buffers[1].last_composition.real_per_goal == (buffers[0].last_composition.real,)
        assert th.equal(pooled.observations["observation"], per_goal.observations["observation"])
        assert th.equal(pooled.rewards, per_goal.rewards)
    env.close()
