"""What the study tests share: a study file written to a folder, a cell's rows trained in this
process (as one Ray job would train them), and an SB3 cell's runs made with SB3 directly."""

import gzip
from pathlib import Path

import pandas as pd

from oymb.experiments.study import Cell
from oymb.training.config import TrainConfig
from oymb.training.trainer import LockstepTrainer

ROOT = Path(__file__).resolve().parents[1]

SB3_CELL = ('[cells.s]\nrunner = "sb3"\nalgo = "DQN"\nenv = "BitFlippingEnv"\n'
            'env_kwargs = { n_bits = 4, continuous = false, max_steps = 4 }\n')
"""The head of a 4-bit BitFlipping DQN cell, for tests to complete."""


def gunzipped(path: Path) -> bytes:
    return gzip.decompress(path.read_bytes())


def study_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


def one_process(config: TrainConfig) -> pd.DataFrame:
    return LockstepTrainer(config).run()


def one_thread(train):
    """``train()`` with one torch thread, as a study's job runs."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return train()
    finally:
        torch.set_num_threads(threads)


def in_this_process(cell: Cell) -> pd.DataFrame:
    """The cell's rows trained here, in one process: one lockstep job, or every SB3 or zoo run."""
    if cell.runner == "lockstep":
        return one_process(cell.config)
    from oymb.experiments.jobs import runner_of

    frames = [one_thread(lambda arm=arm: runner_of(arm).train(arm)[0]) for arm in cell.arms]
    return pd.concat(frames).sort_values(["variant", "run", "episode"], kind="stable").reset_index(drop=True)


def sb3_by_hand(cell: Cell) -> pd.DataFrame:
    """The SB3 cell's runs made directly with SB3 (as notebooks/sb3.ipynb does): per variant and
    seed, each finished episode's steps so far and ``is_success``."""
    from stable_baselines3 import DQN, HerReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.envs import BitFlippingEnv

    from oymb.integrations.sb3 import OYMBReplayBuffer

    class Episodes(BaseCallback):
        def __init__(self):
            super().__init__()
            self.rows = []

        def _on_step(self):
            self.rows += [(self.num_timesteps, int(info["is_success"]))
                          for done, info in zip(self.locals["dones"], self.locals["infos"]) if done]
            return True

    config, frames = cell.config, []
    for variant in config.variants:
        buffer, extra = (HerReplayBuffer, {}) if variant == "her" else (OYMBReplayBuffer, {"lam": config.lam})
        for seed in range(config.seed, config.seed + config.runs):
            env = make_vec_env(lambda: BitFlippingEnv(**config.env_kwargs), config.n_envs)
            model = DQN("MultiInputPolicy", env, replay_buffer_class=buffer, seed=seed,
                        replay_buffer_kwargs=dict(goal_selection_strategy=config.her_strategy,
                                                  n_sampled_goal=config.her_k, **extra),
                        **config.algo_kwargs)
            record = Episodes()
            one_thread(lambda model=model, record=record: model.learn(config.timesteps, callback=record))
            frames.append(pd.DataFrame(record.rows, columns=["timesteps", "success"]).assign(
                variant=variant, seed=seed))
    return pd.concat(frames, ignore_index=True)
