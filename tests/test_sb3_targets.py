"""DoubleDQN (oymb.integrations.sb3_targets): its loss is built on the Double DQN and clipped
targets computed by hand, it is SB3's DQN bit for bit with both off, save/load keeps its
settings and resumes bit for bit, and bad settings fail with one line."""

import numpy as np
import pytest
import torch as th
from stable_baselines3 import DQN, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import BitFlippingEnv
from torch.nn import functional as F

from oymb.integrations.sb3 import OYMBReplayBuffer
from oymb.integrations.sb3_targets import DoubleDQN, return_range

N_BITS = 4
BUFFERS = {"her": (HerReplayBuffer, {}), "oymb": (OYMBReplayBuffer, {"lam": 0.25})}
CLIP = return_range(-1, 0, 0.5)  # (-2, 0): narrow enough that untrained targets cross it


def make(algo, buffer, seed=0, **kwargs):
    """A tiny DQN on 4-bit BitFlipping with "future" goals, on the CPU."""
    cls, buffer_kwargs = BUFFERS[buffer]
    env = make_vec_env(lambda: BitFlippingEnv(n_bits=N_BITS, continuous=False, max_steps=N_BITS), 1)
    settings = dict(policy_kwargs=dict(net_arch=[32]), learning_starts=40, batch_size=16, buffer_size=1000,
                    train_freq=1, target_update_interval=50, exploration_fraction=0.5, device="cpu",
                    seed=seed, replay_buffer_class=cls,
                    replay_buffer_kwargs=dict(goal_selection_strategy="future", n_sampled_goal=2,
                                              **buffer_kwargs))
    return algo("MultiInputPolicy", env, **{**settings, **kwargs})


def parameters(model):
    return [tensor.clone() for tensor in model.policy.state_dict().values()]


def same(a, b):
    return len(a) == len(b) and all(th.equal(x, y) for x, y in zip(a, b))


@pytest.mark.parametrize("buffer", BUFFERS)
@pytest.mark.parametrize("double, clip", [(True, None), (False, CLIP), (True, CLIP)],
                         ids=["double", "clipped", "double-clipped"])
def test_the_loss_is_built_on_the_target_computed_by_hand(buffer, double, clip):
    model = make(DoubleDQN, buffer, double=double, target_clip=clip, learning_starts=10_000)
    model.learn(200)  # fills the buffer, trains nothing
    generator = th.Generator().manual_seed(0)
    with th.no_grad():  # the two networks apart, as training leaves them between copies
        for tensor in model.q_net_target.parameters():
            tensor.add_(th.randn(tensor.shape, generator=generator))
    batch = model.replay_buffer.sample(64)
    model.replay_buffer.sample = lambda *args, **kwargs: batch
    with th.no_grad():
        online, target = model.q_net(batch.next_observations), model.q_net_target(batch.next_observations)
        picked = online.argmax(dim=1, keepdim=True)
        unclipped_double = batch.rewards + (1 - batch.dones) * model.gamma * target.gather(1, picked)
        plain = batch.rewards + (1 - batch.dones) * model.gamma * target.max(dim=1, keepdim=True).values
        by_hand = unclipped_double if double else plain
        if clip is not None:
            by_hand = by_hand.clamp(*clip)
        current = model.q_net(batch.observations).gather(1, batch.actions.long())
    disagree = (picked != target.argmax(dim=1, keepdim=True)) & (batch.dones == 0)
    assert disagree.any(), "the test needs rows where the online and target networks pick apart"
    assert (unclipped_double[disagree] < plain[disagree]).all()  # the double target is never above the max
    if clip is not None:
        assert ((plain < clip[0]) | (plain > clip[1])).any(), "the test needs targets the clip bites on"
    assert th.equal(model.td_targets(batch), by_hand)
    model.train(1, 64)
    loss = model.logger.name_to_value["train/loss"]
    assert loss == F.smooth_l1_loss(current, by_hand).item()
    assert loss != F.smooth_l1_loss(current, plain).item()  # SB3's own target gives another loss


@pytest.mark.parametrize("buffer", BUFFERS)
def test_without_double_or_clip_it_trains_as_sb3s_dqn_bit_for_bit(buffer):
    runs = {}
    for name, algo, kwargs in (("dqn", DQN, {}), ("off", DoubleDQN, dict(double=False)),
                               ("double", DoubleDQN, {})):
        model = make(algo, buffer, max_grad_norm=0.01, **kwargs)  # a norm the gradient clip bites on
        model.learn(300)
        runs[name] = parameters(model)
    assert same(runs["dqn"], runs["off"])
    assert not same(runs["dqn"], runs["double"])  # so the comparison above could fail


@pytest.mark.parametrize("buffer", BUFFERS)
@pytest.mark.parametrize("double, clip", [(True, return_range(-1, 0, 0.95)), (False, None)],
                         ids=["double-clipped", "plain"])
def test_save_and_load_keep_the_settings_and_resume_bit_for_bit(tmp_path, buffer, double, clip):
    # exploration held constant: SB3's schedule runs over each learn() call's own total
    settings = dict(double=double, target_clip=clip, exploration_initial_eps=0.3, exploration_final_eps=0.3)
    whole = make(DoubleDQN, buffer, **settings)
    whole.learn(200)
    half = make(DoubleDQN, buffer, **settings)
    half.learn(100)
    half.save(tmp_path / "model.zip")
    half.save_replay_buffer(tmp_path / "buffer.pkl")  # SB3's own format for its buffers
    # seed=None: SB3's load would reseed numpy, torch and the env (SB3 saves no random state), so
    # resuming is bit for bit only in the same process, the global random state running on
    loaded = DoubleDQN.load(tmp_path / "model.zip", env=half.get_env(), device="cpu", force_reset=False,
                            seed=None)
    loaded.load_replay_buffer(tmp_path / "buffer.pkl", truncate_last_traj=False)
    assert loaded.double is double and loaded.target_clip == clip
    loaded.learn(100, reset_num_timesteps=False)
    assert same(parameters(loaded), parameters(whole))
    assert not same(parameters(loaded), parameters(half))  # it trained on after the load


def test_return_range_of_per_step_rewards():
    assert return_range(-1, 0, 0.9) == pytest.approx((-10, 0))
    assert return_range(0, 1, 0.5, horizon=2) == pytest.approx((0, 1.5))
    assert return_range(-1, -1, 0.9) == pytest.approx((-10, -1))  # an episode may end at its first step
    assert return_range(1, 2, 0.5) == pytest.approx((1, 4))
    assert return_range(-1, 1, 1.0, horizon=3) == (-3.0, 3.0)
    assert return_range(-1, 0, 0) == (-1.0, 0.0)


@pytest.mark.parametrize("args, kwargs, message", [
    ((-1, 0, 1.0), {}, "gamma=1.0 is outside [0, 1) (1 only with a finite horizon)"),
    ((-1, 0, -0.1), {}, "gamma=-0.1 is outside [0, 1)"),
    ((-1, 0, 1.5), dict(horizon=5), "gamma=1.5 is outside [0, 1] with a horizon"),
    ((0, -1, 0.9), {}, "r_min=0 exceeds r_max=-1"),
    ((float("nan"), 0, 0.9), {}, "r_min=nan is not a finite number"),
    ((-1, "0", 0.9), {}, "r_max='0' is not a finite number"),
    ((-1, 0, 0.9), dict(horizon=0), "horizon=0 is not a whole number of steps >= 1"),
    ((-1, 0, 0.9), dict(horizon=2.5), "horizon=2.5 is not a whole number"),
])
def test_return_range_names_the_bad_value(args, kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        return_range(*args, **kwargs)


@pytest.mark.parametrize("kwargs, message", [
    (dict(double="yes"), "double='yes' is not True or False"),
    (dict(target_clip=(0, -1)), r"target_clip=\(0, -1\) is not None or \(low, high\) with low <= high"),
    (dict(target_clip=(-1, 0, 1)), r"target_clip=\(-1, 0, 1\) is not None"),
    (dict(target_clip=-1), "target_clip=-1 is not None"),
    (dict(target_clip=(float("nan"), 0)), r"target_clip=\(nan, 0\) is not None"),
])
def test_bad_settings_name_the_bad_value(kwargs, message):
    with pytest.raises(ValueError, match=message):
        make(DoubleDQN, "her", **kwargs)


def test_a_loaded_setting_is_checked_too(tmp_path):
    model = make(DoubleDQN, "her", target_clip=CLIP)
    model.save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match=r"target_clip=\[1, 0\] is not None"):
        DoubleDQN.load(tmp_path / "model.zip", env=model.get_env(), target_clip=[1, 0])
    assert np.allclose(DoubleDQN.load(tmp_path / "model.zip", env=model.get_env()).target_clip, CLIP)
