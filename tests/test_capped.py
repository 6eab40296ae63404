"""The rule for lambda (``oymb-capped``): the box's guaranteed share at most CAP times HER's own
success share, in both runners and through the registry."""

import numpy as np
import pytest
from conftest import resumed_after_a_kill
from stable_baselines3 import DQN
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import BitFlippingEnv
from test_sampler import filled

from oymb.core.buffer import HER, REAL
from oymb.core.cap import CAP, capped
from oymb.core.sampler import draw
from oymb.core.samplers.oymb_capped import OYMBCappedSampler, her_share
from oymb.core.variants import VARIANTS
from oymb.experiments.jobs import RUNNERS
from oymb.experiments.result_files import csv_bytes
from oymb.integrations.sb3_capped import OYMBCappedReplayBuffer
from oymb.training.config import TrainConfig
from oymb.training.trainer import LockstepTrainer


@pytest.mark.parametrize("real,her,zeros,expected", [
    (5, 5, 490, 3),     # share 0.02: cap 0.04, round(64 x 0.04) = 3 tuples, not lambda's 16
    (100, 100, 100, 16),  # share 2/3: the cap is above lambda 0.25, the box as oymb's
    (0, 0, 300, 0),     # no successes: HER's uniform draw
])
def test_the_capped_box_draws_at_most_cap_times_the_memorys_success_share(robo_env, real, her, zeros,
                                                                          expected):
    memory = filled(robo_env, real=real, her=her, zeros=zeros)
    share = (memory.count[REAL][0] + memory.count[HER][0]) / memory.size[0]
    assert her_share(memory, np.array([0]))[0] == pytest.approx(share)
    config = TrainConfig("robo-medium", runs=1, episodes=1, variants=("oymb-capped",), lam=0.25).resolve()
    sampler = OYMBCappedSampler(config, np.array([0]))
    uniforms = np.random.default_rng(0).random((1, 64))
    drawn = sampler.sample(memory, uniforms, np.array([0]))
    assert drawn.real[0] + drawn.relabelled[0] == expected
    same = draw(memory, np.array([min(0.25, CAP * share)]), uniforms)
    assert np.array_equal(drawn.indices, same.indices)
    assert capped(0.25, share) == min(0.25, CAP * share)


def test_oymb_capped_trains_and_resumes_to_the_same_rows(tmp_path):
    config = TrainConfig("robo-medium", runs=2, episodes=6, variants=("oymb", "oymb-capped"))
    frame = LockstepTrainer(config).run()
    guaranteed = frame.real_fraction + frame.her_fraction
    mine, box = frame[frame.variant == "oymb-capped"], frame[frame.variant == "oymb"]
    assert guaranteed[mine.index].max() <= guaranteed[box.index].max()
    resumed = resumed_after_a_kill(config, tmp_path, saves=(1, 7), lost_steps=150)
    assert csv_bytes(resumed.run()) == csv_bytes(frame)


def drawn_success_share(buffer, batches=200, size=256):
    """The share of successful tuples in ``batches`` of HerReplayBuffer's own draw from ``buffer``."""
    successes = drawn = 0
    for _ in range(batches):
        sample = super(OYMBCappedReplayBuffer, buffer).sample(size)  # OYMBReplayBuffer at lambda 0
        successes += int((sample.rewards == 0).sum())  # BitFlippingEnv: 0 at the goal, -1 elsewhere
        drawn += size
    return successes / drawn


@pytest.mark.parametrize("strategy", ["final", "future", "episode"])
def test_the_sb3_buffer_knows_the_success_share_of_hers_own_minibatches(strategy):
    env = make_vec_env(lambda: BitFlippingEnv(n_bits=6, continuous=False, max_steps=6), 2)
    model = DQN("MultiInputPolicy", env, replay_buffer_class=OYMBCappedReplayBuffer,
                replay_buffer_kwargs=dict(lam=1.0, goal_selection_strategy=strategy, n_sampled_goal=4),
                policy_kwargs=dict(net_arch=[32]), learning_starts=100, batch_size=32, buffer_size=5000,
                exploration_fraction=0.5, seed=0)
    model.learn(600)
    buffer = model.replay_buffer
    share = buffer.her_share()
    assert 0 < share < 0.5  # below lambda / CAP: the cap binds
    buffer.lam = 0.0
    np.random.seed(1)
    assert drawn_success_share(buffer) == pytest.approx(share, abs=0.01)
    buffer.lam = 1.0
    buffer.sample(64)
    made = buffer.last_composition
    assert made.real + made.relabelled == round(64 * CAP * share) and buffer.lam == 1.0


def test_oymb_capped_runs_in_stable_baselines3():
    runner = RUNNERS["sb3"]
    config = runner.from_spec({"algo": "DQN", "env": "BitFlippingEnv", "env_kwargs": {"n_bits": 5},
                               "timesteps": 600, "variants": ["oymb", "oymb-capped"], "lam": 1.0,
                               "algo_kwargs": {"learning_starts": 100}})
    assert VARIANTS["oymb-capped"].sb3_buffer == "oymb.integrations.sb3_capped:OYMBCappedReplayBuffer"
    rows, _, diagnostics = runner.train(config)
    guaranteed = rows.batch_real + rows.batch_relabelled
    assert guaranteed[rows.variant == "oymb-capped"].mean() < guaranteed[rows.variant == "oymb"].mean()
    assert set(diagnostics.variant) == {"oymb", "oymb-capped"}
