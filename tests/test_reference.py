"""The plain reference agent and the lockstep trainer compute the same algorithm."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from oymb.core.variants import DEFAULT_VARIANTS, VARIANTS
from oymb.training.config import TrainConfig
from oymb.training.reference import IMPLEMENTED, Priorities, train_reference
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


def assert_the_same_run(reference, trainer, frame, actions, losses) -> None:
    """The reference agent's run is the lockstep trainer's: the same actions and rows, the same
    losses and weights up to float order."""
    assert reference.actions == actions
    np.testing.assert_allclose(reference.losses, losses, rtol=1e-4, atol=1e-7)
    layers = reference.network.layers
    ours = [t for layer in layers for t in (layer.weight.detach().T, layer.bias.detach()[None])]
    for theirs, mine in zip(trainer.dqn.params, ours):
        # a few hundred Adam steps apart in op order (autograd against the written-out gradient)
        torch.testing.assert_close(theirs[0], mine, rtol=1e-4, atol=2e-6)
    exact = [c for c in frame.columns if c != "loss"]
    assert list(reference.frame.columns) == list(frame.columns)
    pd.testing.assert_frame_equal(reference.frame[exact], frame[exact], check_dtype=False)
    np.testing.assert_allclose(reference.frame.loss, frame.loss, rtol=1e-4)


AGREEMENT_CASES = [
    ("robo-medium", 3, "oymb", "final", 0),
    ("mountaincar", 2, "her", "final", 0),
    ("robo-hard", 2, "oymb", "future", 0),
    ("lunarlander", 4, "oymb", "final", 0),
    ("robo-multi", 8, "oymb", "final", 0),
    ("robo-multi", 8, "oymb-goals", "future", 20),  # real successes of two goals: a split
    ("robo-medium", 3, "oymb-real", "final", 0),
    ("robo-hard", 2, "oymb-her", "future", 0),
    ("robo-medium", 3, "oymb-capped", "final", 0),
]
PRIORITISED_CASES = [
    ("robo-medium", 1, "per", "final"),
    ("mountaincar", 1, "oymb-per", "final"),
    ("robo-hard", 1, "oymb-per", "future"),
]
RESUME_CASES = {  # each variant's byte-identical resume: (test file, test)
    "her": ("test_reliability.py", "test_sigkill_then_resume_gives_the_same_bytes"),  # default variants
    "oymb": ("test_reliability.py", "test_sigkill_then_resume_gives_the_same_bytes"),
    "per": ("test_per.py", "test_a_per_job_resumed_from_its_checkpoint_chain_gives_the_same_rows"),
    "oymb-per": ("test_per.py", "test_a_per_job_resumed_from_its_checkpoint_chain_gives_the_same_rows"),
    "oymb-goals": ("test_multi_goal.py",
                   "test_a_robo_multi_job_resumed_from_its_checkpoint_chain_gives_the_same_rows"),
    "oymb-real": ("test_one_pool.py", "test_oymb_real_and_oymb_her_train_and_resume_to_the_same_rows"),
    "oymb-her": ("test_one_pool.py", "test_oymb_real_and_oymb_her_train_and_resume_to_the_same_rows"),
    "oymb-capped": ("test_capped.py", "test_oymb_capped_trains_and_resumes_to_the_same_rows"),
}


@pytest.mark.parametrize("variant", VARIANTS)
def test_every_registered_variant_has_a_reference_and_a_resume_case(variant):
    """A new sampler is not done until the plain agent implements it, a test shows the two agree,
    and a resumed job gives its rows."""
    exempt = VARIANTS[variant].reference  # a variant the plain agent leaves out says why, in its entry
    assert (variant in IMPLEMENTED and variant in {case[2] for case in AGREEMENT_CASES + PRIORITISED_CASES}) \
        or (variant not in IMPLEMENTED and len(exempt.split()) >= 3), variant
    file, test = RESUME_CASES[variant]
    source = (Path(__file__).parent / file).read_text()
    body = source[source.index(f"def {test}("):]
    body = body[:body.find("\ndef ", 1) if "\ndef " in body[1:] else len(body)]
    assert f'"{variant}"' in body or variant in DEFAULT_VARIANTS


def test_the_reference_agent_refuses_a_variant_it_does_not_implement(monkeypatch):
    with pytest.raises(ValueError) as caught:
        train_reference(TrainConfig("robo-easy", episodes=1), variant="oymb-cap")
    assert "does not implement variant 'oymb-cap'" in str(caught.value) and "\n" not in str(caught.value)
    monkeypatch.delitem(IMPLEMENTED, "per")  # a registered sampler whose reference is not written
    with pytest.raises(ValueError, match="does not implement variant 'per' \\(a registered variant\\)"):
        train_reference(TrainConfig("robo-easy", episodes=1), variant="per")


@pytest.mark.parametrize("task,episodes,variant,strategy,run", AGREEMENT_CASES)
def test_reference_agent_and_lockstep_trainer_agree(task, episodes, variant, strategy, run):
    config = TrainConfig(task, runs=1, episodes=episodes, variants=(variant,), her_strategy=strategy,
                         first_run=run)
    reference = train_reference(config, run=run, variant=variant)
    trainer, frame, actions, losses = lockstep_trace(config)
    assert len(actions) >= 200  # a few hundred updates, greedy ones among them
    assert_the_same_run(reference, trainer, frame, actions, losses)
    if variant == "oymb-goals":
        assert (frame.real_fraction_medium > 0).any()


DQN_SETTING_CASES = [  # each setting that moves the lockstep DQN towards SB3's, one at a time
    {"target_update": 40},
    {"target_update": 40, "target_tau": 0.5},
    {"target_tau": 0.25},
    {"loss": "huber"},
    {"max_grad_norm": 0.5},
    {"learning_starts": 120},
    {"learning_rate": 5e-4},
    {"hidden": (64, 64)},
    {"epsilon_end": 0.2, "epsilon_horizon": 0.5},
    {"loss": "huber", "max_grad_norm": 10.0, "target_update": 50, "learning_starts": 60},
    {"learning_starts": 100, "target_update": 30, "target_tau": 0.005},  # Polyak steps before learning
]


@pytest.mark.parametrize("changes", DQN_SETTING_CASES,
                         ids=lambda c: ",".join(f"{k}={v}" for k, v in c.items()))
def test_reference_agent_and_lockstep_trainer_agree_under_each_dqn_setting(changes):
    config = TrainConfig("robo-medium", runs=1, episodes=3, variants=("oymb",), **changes)
    reference = train_reference(config, variant="oymb")
    trainer, frame, actions, losses = lockstep_trace(config)
    assert_the_same_run(reference, trainer, frame, actions, losses)
    if changes.get("learning_starts"):
        assert len(losses) == int(frame.steps.sum()) - changes["learning_starts"]


@pytest.mark.parametrize("task,episodes,variant,strategy", PRIORITISED_CASES)
def test_reference_agent_and_lockstep_trainer_agree_under_prioritised_replay(
        task, episodes, variant, strategy, monkeypatch):
    """The two compute the same TD errors, hence the same priorities to rounding. Rounding alone
    (autograd against the hand-written gradient, different on another CPU's kernels) would in
    time move a draw across a slot's boundary, so the reference takes the trainer's priorities
    after each update, bit for bit: then every draw, weight, action and loss of the whole run
    must agree."""
    config = TrainConfig(task, runs=1, episodes=episodes, variants=(variant,), her_strategy=strategy,
                         lam=0.25, delta=1.0, lam_limit=0.25)
    trainer = LockstepTrainer(config)
    sampler = trainer.samplers.groups[0]
    drawn_by_trainer, written = [], []
    sample, learned = sampler.sample, sampler.update_priorities

    def recording_sample(memory, uniforms, agents):
        drawn = sample(memory, uniforms, agents)
        drawn_by_trainer.append((drawn.indices[0].copy(), drawn.weights[0].copy()))
        return drawn

    def recording_learned(agents, indices, td_errors):
        learned(agents, indices, td_errors)
        slots = indices[0].copy()
        written.append((slots, sampler.trees.get(np.zeros_like(slots), slots), float(sampler.max_priority[0]),
                        td_errors[0].copy()))

    sampler.sample, sampler.update_priorities = recording_sample, recording_learned
    _, _, actions, losses = lockstep_trace(trainer)

    drawn_by_reference, theirs = [], iter(written)
    draw, update = Priorities.draw, Priorities.update

    def recording_draw(self, u, size, beta, part):
        slots, weights = draw(self, u, size, beta, part)
        drawn_by_reference.append((slots, weights, part))
        return slots, weights

    def taking_the_trainers_priorities(self, slots, td_errors):
        our_slots, leaves, largest, our_errors = next(theirs)
        assert np.array_equal(slots, our_slots)
        np.testing.assert_allclose(td_errors, our_errors, rtol=1e-3, atol=1e-5)
        update(self, slots, our_errors)  # the reference's rule on the trainer's errors, ...
        np.testing.assert_allclose(self.p[slots], leaves, rtol=1e-12)
        assert self.largest == pytest.approx(largest, rel=1e-12)
        self.p[slots], self.largest = leaves, largest  # ... and the trainer's bits

    monkeypatch.setattr(Priorities, "draw", recording_draw)
    monkeypatch.setattr(Priorities, "update", taking_the_trainers_priorities)
    reference = train_reference(config, run=0, variant=variant)

    assert len(drawn_by_reference) == len(drawn_by_trainer) == len(written) >= 150
    for (slots, weights, part), (our_indices, our_weights) in zip(drawn_by_reference, drawn_by_trainer):
        assert np.array_equal(slots[part], our_indices[part])
        np.testing.assert_allclose(np.where(part, weights, 1.0), our_weights, rtol=1e-6)
    assert reference.actions == actions
    np.testing.assert_allclose(reference.losses, losses, rtol=1e-4, atol=1e-7)
    assert (drawn_by_trainer[0][1] <= 1).all() and (drawn_by_trainer[-1][1] > 0).all()
    assert any((w < 1).any() for _, w in drawn_by_trainer)  # importance weights were in play
