"""The plain reference agent and the lockstep trainer compute the same algorithm."""

import numpy as np
import pandas as pd
import pytest
import torch

from oymb.training.config import TrainConfig
from oymb.training.reference import Priorities, train_reference
from oymb.training.trainer import LockstepTrainer


def lockstep_trace(config: TrainConfig | LockstepTrainer):
    """Train one agent with the lockstep trainer, recording its actions and losses."""
    trainer = config if isinstance(config, LockstepTrainer) else LockstepTrainer(config)
    actions, losses = [], []
    act, update = trainer._act, trainer.dqn.update

    def recording_act(*args):
        chosen = act(*args)
        actions.extend(chosen.tolist())
        return chosen

    def recording_update(*args):
        result = update(*args)
        losses.extend(result.loss.tolist())
        return result

    trainer._act, trainer.dqn.update = recording_act, recording_update
    frame = trainer.run()
    return trainer, frame, actions, losses


@pytest.mark.parametrize("task,episodes,variant,strategy,run", [
    ("robo-medium", 3, "oymb", "final", 0),
    ("mountaincar", 2, "her", "final", 0),
    ("robo-hard", 2, "oymb", "future", 0),
    ("lunarlander", 4, "oymb", "final", 0),
    ("robo-multi", 8, "oymb", "final", 0),
    ("robo-multi", 8, "oymb-goals", "future", 20),  # real successes of two goals: a split
])
def test_reference_agent_and_lockstep_trainer_agree(task, episodes, variant, strategy, run):
    config = TrainConfig(task, runs=1, episodes=episodes, variants=(variant,), her_strategy=strategy,
                         first_run=run)
    reference = train_reference(config, run=run, variant=variant)
    trainer, frame, actions, losses = lockstep_trace(config)
    assert len(actions) >= 200  # a few hundred updates, greedy ones among them
    assert reference.actions == actions
    np.testing.assert_allclose(reference.losses, losses, rtol=1e-4, atol=1e-7)
    layers = reference.network.layers
    ours = [t for layer in layers for t in (layer.weight.detach().T, layer.bias.detach()[None])]
    for theirs, mine in zip(trainer.dqn.params, ours):
        torch.testing.assert_close(theirs[0], mine, rtol=1e-4, atol=1e-6)
    exact = [c for c in frame.columns if c != "loss"]
    assert list(reference.frame.columns) == list(frame.columns)
    pd.testing.assert_frame_equal(reference.frame[exact], frame[exact], check_dtype=False)
    if variant == "oymb-goals":
        assert (frame.real_fraction_medium > 0).any()
    np.testing.assert_allclose(reference.frame.loss, frame.loss, rtol=1e-4)


AGREED_STEPS = 90
"""Under prioritised replay the two agree exactly this long (measured: 96 to 169 updates):
autograd and the hand-written gradient round TD errors differently in the last bits, the
priorities follow them, and in time a draw lands on the other side of a slot's boundary."""


@pytest.mark.parametrize("task,episodes,variant,strategy", [
    ("robo-medium", 1, "per", "final"),
    ("mountaincar", 1, "oymb-per", "final"),
    ("robo-hard", 1, "oymb-per", "future"),
])
def test_reference_agent_and_lockstep_trainer_agree_under_prioritised_replay(
        task, episodes, variant, strategy, monkeypatch):
    config = TrainConfig(task, runs=1, episodes=episodes, variants=(variant,), her_strategy=strategy,
                         lam=0.25, delta=1.0, lam_limit=0.25)
    theirs = []
    draw = Priorities.draw

    def recording_draw(self, u, size, beta, part):
        slots, weights = draw(self, u, size, beta, part)
        theirs.append((np.where(part, slots, -1), weights))
        return slots, weights

    monkeypatch.setattr(Priorities, "draw", recording_draw)
    reference = train_reference(config, run=0, variant=variant)
    trainer = LockstepTrainer(config)
    ours, sampler = [], trainer.samplers.groups[0]
    sample = sampler.sample

    def recording_sample(memory, uniforms, agents):
        drawn = sample(memory, uniforms, agents)
        part = np.arange(drawn.indices.shape[1]) >= drawn.n_real[0] + drawn.n_her[0]
        ours.append((np.where(part, drawn.indices[0], -1), drawn.weights[0]))
        return drawn

    sampler.sample = recording_sample
    _, _, actions, losses = lockstep_trace(trainer)
    for (their_slots, their_weights), (our_slots, our_weights) in zip(theirs[:AGREED_STEPS], ours):
        assert np.array_equal(their_slots, our_slots)
        np.testing.assert_allclose(their_weights, our_weights, rtol=1e-2)  # small |TD| amplify rounding
    assert reference.actions[:AGREED_STEPS] == actions[:AGREED_STEPS]
    np.testing.assert_allclose(reference.losses[:AGREED_STEPS], losses[:AGREED_STEPS], rtol=1e-4, atol=1e-7)
    assert (ours[0][1] <= 1).all() and (ours[-1][1] > 0).all()
