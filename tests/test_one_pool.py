"""The variants that take the box apart: ``oymb-real`` (the guaranteed share from the real pool
only) and ``oymb-her`` (from the relabelled pool only), in both runners, through the registry."""

import numpy as np
import pytest
from conftest import resumed_after_a_kill
from test_sampler import filled

from oymb.core.buffer import HER, REAL
from oymb.core.sampler import draw
from oymb.core.samplers.one_pool import draw_from
from oymb.core.variants import VARIANTS
from oymb.experiments.jobs import RUNNERS
from oymb.experiments.result_files import csv_bytes
from oymb.training.config import TrainConfig
from oymb.training.trainer import LockstepTrainer


def test_each_one_pool_draw_is_the_box_with_the_other_pool_empty(robo_env):
    memory = filled(robo_env, real=20, her=40, zeros=100)
    assert memory.count[REAL][0] > 0 and memory.count[HER][0] > 0
    uniforms = np.random.default_rng(3).random((1, 64))
    both = draw(memory, np.array([0.5]), uniforms)
    real = draw_from(memory, "real", np.array([0.5]), uniforms, np.array([0]))
    relabelled = draw_from(memory, "relabelled", np.array([0.5]), uniforms, np.array([0]))
    n_real = min(32, int(memory.count[REAL][0]))
    assert (real.real[0], real.relabelled[0], real.rest[0]) == (n_real, 0, 64 - n_real)
    assert (relabelled.real[0], relabelled.relabelled[0], relabelled.rest[0]) == (0, 32, 32)
    assert np.array_equal(real.indices[0, :n_real], both.indices[0, :n_real])  # the same real part
    assert set(relabelled.indices[0, :32]) <= set(memory.pool[HER][0, : memory.count[HER][0]].tolist())


def test_oymb_real_and_oymb_her_train_and_resume_to_the_same_rows(tmp_path):
    config = TrainConfig("robo-medium", runs=2, episodes=6, variants=("her", "oymb-real", "oymb-her"))
    frame = LockstepTrainer(config).run()
    parts = frame.groupby("variant")[["real_fraction", "her_fraction"]].max()
    assert parts.loc["oymb-real", "her_fraction"] == 0 and parts.loc["oymb-her", "real_fraction"] == 0
    assert parts.loc["oymb-her", "her_fraction"] > 0
    resumed = resumed_after_a_kill(config, tmp_path, saves=(1, 7), lost_steps=150)
    assert csv_bytes(resumed.run()) == csv_bytes(frame)


@pytest.mark.parametrize("variant", ["oymb-real", "oymb-her"])
def test_oymb_real_and_oymb_her_run_in_stable_baselines3(variant):
    runner = RUNNERS["sb3"]
    config = runner.from_spec({"algo": "DQN", "env": "BitFlippingEnv", "env_kwargs": {"n_bits": 5},
                               "timesteps": 600, "variants": ["her", variant], "lam": 0.5,
                               "algo_kwargs": {"learning_starts": 100}})
    assert VARIANTS[variant].sb3_buffer.startswith("oymb.integrations.sb3_pools:")
    rows, _, diagnostics = runner.train(config)
    mine = rows[(rows.variant == variant) & rows.batch_real.notna()]
    empty = "batch_relabelled" if variant == "oymb-real" else "batch_real"
    assert len(mine) and (mine[empty] == 0).all()
    assert set(diagnostics.variant) == {"her", variant}
