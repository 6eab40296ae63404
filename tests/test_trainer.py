"""The lockstep trainer: independence, batching tolerance, determinism, learning."""

import numpy as np
import pandas as pd
import pytest
import torch

from oymb.envs.tasks import make_goal_env
from oymb.experiments.result_files import csv_bytes
from oymb.experiments.run import train
from oymb.training.config import TrainConfig, agent_seed
from oymb.training.divergence import DivergenceError
from oymb.training.episodes import COLUMNS
from oymb.training.trainer import LockstepTrainer


def agent_params(trainer: LockstepTrainer, agent: int) -> list[torch.Tensor]:
    return [p[agent].clone() for p in trainer.dqn.params]


def trajectory(trainer: LockstepTrainer, agent: int) -> pd.DataFrame:
    variant, run = trainer.agents[agent]
    frame = trainer.results()
    return frame[(frame.variant == variant) & (frame.run == run)].reset_index(drop=True)


def test_changing_one_runs_seed_leaves_the_others_bit_for_bit():
    config = TrainConfig("robo-easy", runs=3, episodes=6)
    seeds = [agent_seed(0, r) for r in range(3)]
    a = LockstepTrainer(config, run_seeds=seeds)
    b = LockstepTrainer(config, run_seeds=[seeds[0], 12345, seeds[2]])
    a.run(), b.run()
    for agent, (variant, run) in enumerate(a.agents):
        same_params = all(torch.equal(x, y) for x, y in zip(agent_params(a, agent), agent_params(b, agent)))
        same_rows = trajectory(a, agent).equals(trajectory(b, agent))
        if run == 1:
            assert not same_rows
        else:
            assert same_params and same_rows, (variant, run)


def test_an_agent_alone_and_inside_a_30_agent_batch_agree():
    alone = LockstepTrainer(TrainConfig("lunarlander", runs=1, episodes=50, variants=("oymb",)))
    crowd = LockstepTrainer(TrainConfig("lunarlander", runs=15, episodes=50))
    k = crowd.agents.index(("oymb", 0))
    for _ in range(300):
        alone.step(), crowd.step()
    for x, y in zip(agent_params(alone, 0), agent_params(crowd, k)):
        torch.testing.assert_close(x, y, rtol=1e-4, atol=1e-6)
    assert np.array_equal(alone.obs[0], crowd.obs[k])


def test_a_finished_agent_keeps_its_weights_while_the_others_train():
    trainer = LockstepTrainer(TrainConfig("robo-easy", runs=3, episodes=2))
    while not trainer.finished.any():
        trainer.step()
    done = int(np.flatnonzero(trainer.finished)[0])
    frozen, running = agent_params(trainer, done), int(np.flatnonzero(~trainer.finished)[0])
    before = agent_params(trainer, running)
    for _ in range(5):
        trainer.step()
    assert all(torch.equal(x, y) for x, y in zip(frozen, agent_params(trainer, done)))
    assert not all(torch.equal(x, y) for x, y in zip(before, agent_params(trainer, running)))


def test_same_seed_same_csv_bytes(tmp_path):
    config = TrainConfig("mountaincar", runs=2, episodes=2)
    train(config, tmp_path / "a", progress=False)
    train(config, tmp_path / "b", progress=False)
    a, b = (tmp_path / d / "mountaincar.csv.gz" for d in "ab")
    assert a.read_bytes() == b.read_bytes()
    frame = pd.read_csv(a)
    assert list(frame.columns) == COLUMNS
    assert len(frame) == 2 * 2 * 2


def test_paired_runs_share_their_start_across_variants():
    trainer = LockstepTrainer(TrainConfig("lunarlander", runs=2, episodes=2))
    her0, oymb0 = trainer.agents.index(("her", 0)), trainer.agents.index(("oymb", 0))
    assert np.array_equal(trainer.obs[her0], trainer.obs[oymb0])
    for x, y in zip(agent_params(trainer, her0), agent_params(trainer, oymb0)):
        assert torch.equal(x, y)
    assert not np.array_equal(trainer.obs[her0], trainer.obs[trainer.agents.index(("her", 1))])


def random_play_success_rate(episodes: int) -> float:
    env, rng, wins = make_goal_env("robo-easy"), np.random.default_rng(0), 0
    for seed in range(episodes):
        env.reset(seed=seed)
        while True:
            _, reward, terminated, truncated, _ = env.step(int(rng.integers(3)))
            if terminated or truncated:
                wins += int(reward)
                break
    return wins / episodes


def test_both_variants_learn_robo_easy_well_above_random_play():
    random_rate = random_play_success_rate(300)
    assert 0.45 < random_rate < 0.7  # about 57%
    trainer = LockstepTrainer(TrainConfig("robo-easy", episodes=50))  # the paper's 5 runs
    frame = trainer.run()
    last = frame[frame.episode >= 40]
    rates = last.groupby("variant").success.mean()
    assert (rates >= max(0.8, random_rate + 0.2)).all(), rates
    oymb = frame[frame.variant == "oymb"]
    assert (oymb.lam == 0.25).all() and frame[frame.variant == "her"].lam.isna().all()
    guaranteed = oymb.real_fraction + oymb.her_fraction
    assert (guaranteed <= 0.25).all()
    assert (guaranteed[oymb.episode >= 40] == 0.25).all()  # 16 of 64 once the pools fill
    # real-goal tuples come first: once the goal is found, no HER tuples are needed
    assert (oymb[oymb.episode == 49].real_fraction == 0.25).all()


def test_epsilon_anneals_linearly_between_episodes():
    trainer = LockstepTrainer(TrainConfig("robo-easy", runs=1, episodes=5))
    frame = trainer.run()
    assert frame[frame.variant == "her"].epsilon.round(6).tolist() == [1.0, 0.7525, 0.505, 0.2575, 0.01]


def test_non_finite_values_stop_the_run_naming_the_agent():
    trainer = LockstepTrainer(TrainConfig("robo-easy", runs=2, episodes=3))
    trainer.step()
    trainer.dqn.params[0][3].fill_(float("nan"))  # agent 3 is (oymb, 1)
    with pytest.raises(DivergenceError, match="robo-easy, variant oymb, run 1, episode 0"):
        trainer.step()


@pytest.mark.parametrize("task", ["robo-medium", "lunarlander"])
def test_a_job_split_into_chunks_of_runs_gives_the_unsplit_jobs_rows(task):
    # robo-medium: 3 actions, so the tensors' lengths vary in their last SIMD vector with the
    # agent count (docs/design.md, "Lockstep training")
    episodes = 3 if task == "lunarlander" else 12
    whole = LockstepTrainer(TrainConfig(task, runs=4, episodes=episodes)).run()
    chunks = [LockstepTrainer(TrainConfig(task, runs=runs, episodes=episodes, first_run=first)).run()
              for first, runs in ((0, 1), (1, 3))]
    joined = pd.concat(chunks).sort_values(["variant", "run", "episode"], kind="stable")
    assert csv_bytes(joined.reset_index(drop=True)) == csv_bytes(whole)
    assert sorted(set(chunks[1].run)) == [1, 2, 3]


def test_a_one_variant_job_gives_that_variants_rows_of_the_two_variant_job():
    """So studies train a HER run once for every cell that shares its seed and settings."""
    both = LockstepTrainer(TrainConfig("mountaincar", runs=3, episodes=4)).run()
    for variant in ("her", "oymb"):
        alone = LockstepTrainer(TrainConfig("mountaincar", runs=3, episodes=4, variants=(variant,))).run()
        part = both[both.variant == variant].reset_index(drop=True)
        assert csv_bytes(alone) == csv_bytes(part)


def test_epsilon_horizon_one_is_the_whole_run_and_a_fifth_reaches_the_floor_early():
    config = TrainConfig("robo-easy", runs=1, episodes=10, variants=("her",))
    default = LockstepTrainer(config).run()
    explicit = LockstepTrainer(TrainConfig("robo-easy", runs=1, episodes=10, variants=("her",),
                                           epsilon_horizon=1.0)).run()
    pd.testing.assert_frame_equal(default, explicit)
    fast = LockstepTrainer(TrainConfig("robo-easy", runs=1, episodes=10, variants=("her",),
                                       epsilon_horizon=0.2)).run()
    assert fast.epsilon.round(6).tolist() == [1.0] + [0.01] * 9
