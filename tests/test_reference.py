"""The plain reference agent and the lockstep trainer compute the same algorithm."""

import numpy as np
import pandas as pd
import pytest
import torch

from oymb.config import TrainConfig
from oymb.reference import train_reference
from oymb.trainer import LockstepTrainer


def lockstep_trace(config: TrainConfig):
    """Train one agent with the lockstep trainer, recording its actions and losses."""
    trainer = LockstepTrainer(config)
    actions, losses = [], []
    act, update = trainer._act, trainer.dqn.update

    def recording_act(*args):
        chosen = act(*args)
        actions.extend(chosen.tolist())
        return chosen

    def recording_update(*args):
        loss = update(*args)
        losses.extend(loss.tolist())
        return loss

    trainer._act, trainer.dqn.update = recording_act, recording_update
    frame = trainer.run()
    return trainer, frame, actions, losses


@pytest.mark.parametrize("task,episodes,variant,strategy", [
    ("robo-medium", 3, "oymb", "final"),
    ("mountaincar", 2, "her", "final"),
    ("robo-hard", 2, "oymb", "future"),
    ("lunarlander", 4, "oymb", "final"),
])
def test_reference_agent_and_lockstep_trainer_agree(task, episodes, variant, strategy):
    config = TrainConfig(task, runs=1, episodes=episodes, variants=(variant,), her_strategy=strategy)
    reference = train_reference(config, run=0, variant=variant)
    trainer, frame, actions, losses = lockstep_trace(config)
    assert len(actions) >= 200  # a few hundred updates, greedy ones among them
    assert reference.actions == actions
    np.testing.assert_allclose(reference.losses, losses, rtol=1e-4, atol=1e-7)
    layers = reference.network.layers
    ours = [t for layer in layers for t in (layer.weight.detach().T, layer.bias.detach()[None])]
    for theirs, mine in zip(trainer.dqn.params, ours):
        torch.testing.assert_close(theirs[0], mine, rtol=1e-4, atol=1e-6)
    exact = ["task", "variant", "run", "episode", "steps", "success", "cumulative_successes",
             "epsilon", "lam", "nonzero_fraction", "real_fraction", "her_fraction"]
    pd.testing.assert_frame_equal(reference.frame[exact], frame[exact], check_dtype=False)
    np.testing.assert_allclose(reference.frame.loss, frame.loss, rtol=1e-4)
