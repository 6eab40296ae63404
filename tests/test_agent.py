"""The batched DQN: its hand-written gradient against autograd, and the thread state it leaves."""

import math

import numpy as np
import pytest
import torch

from oymb.core.agent import DQNStack, FusedAdam, padded
from oymb.core.buffer import Transitions


def random_batch(rng, agents=3, batch=16, obs_dim=5, goal_dim=2, actions=4) -> Transitions:
    return Transitions(
        obs=rng.uniform(-2, 2, (agents, batch, obs_dim)).astype(np.float32),
        goal=rng.uniform(-2, 2, (agents, batch, goal_dim)).astype(np.float32),
        action=rng.integers(actions, size=(agents, batch)),
        reward=(rng.random((agents, batch)) < 0.3).astype(np.float32),
        next_obs=rng.uniform(-2, 2, (agents, batch, obs_dim)).astype(np.float32),
        terminated=(rng.random((agents, batch)) < 0.2).astype(np.float32),
    )


def small_stack(seeds=(1, 2, 3)) -> DQNStack:
    """Networks 7 -> 8 -> 6 -> 4 on inputs bounded by [-2, 2]."""
    return DQNStack(list(seeds), 7, 4, (8, 6), 1e-3, 0.99, -np.full(7, 2.0), np.full(7, 2.0))


def autograd_loss(dqn: DQNStack, params, batch: Transitions) -> torch.Tensor:
    """Sum over agents of the mean-squared TD error, computed the plain way."""
    def forward(layers, obs):
        x = torch.from_numpy(np.concatenate([obs, batch.goal], axis=-1))
        x = (x - torch.from_numpy(dqn.centre)) / torch.from_numpy(dqn.half_range)
        for i in range(0, len(layers), 2):
            x = torch.bmm(x, layers[i]) + layers[i + 1]
            if i + 2 < len(layers):
                x = torch.relu(x)
        return x

    with torch.no_grad():
        next_q = forward([t.clone() for t in dqn.target], batch.next_obs).max(dim=-1).values
        target = torch.from_numpy(batch.reward) + 0.99 * (1 - torch.from_numpy(batch.terminated)) * next_q
    q = forward(params, batch.obs).gather(-1, torch.from_numpy(batch.action).unsqueeze(-1)).squeeze(-1)
    return ((q - target) ** 2).mean(dim=1)


def test_update_uses_autograds_gradient_and_loss():
    rng = np.random.default_rng(0)
    dqn = small_stack()
    for target in dqn.target:  # a target network that differs from the online one
        target.mul_(0.5)
    batch = random_batch(rng)
    params = [p.clone().requires_grad_() for p in dqn.params]
    expected = autograd_loss(dqn, params, batch)
    expected.sum().backward()
    loss, _ = dqn.update(batch, np.arange(3))
    np.testing.assert_allclose(loss, expected.detach().numpy(), rtol=1e-5)
    for grad, param in zip(dqn.grads, params):
        torch.testing.assert_close(grad, param.grad, rtol=1e-4, atol=1e-6)


def test_update_of_some_agents_gives_the_others_no_gradient():
    rng = np.random.default_rng(1)
    dqn = small_stack()
    full = random_batch(rng)
    some = Transitions(*(f[[0, 2]] for f in full))
    params = [p.clone().requires_grad_() for p in dqn.params]
    autograd_loss(dqn, params, full).sum().backward()
    dqn.update(some, np.array([0, 2]))
    for grad, param in zip(dqn.grads, params):
        assert (grad[1] == 0).all()
        torch.testing.assert_close(grad[[0, 2]], param.grad[[0, 2]], rtol=1e-4, atol=1e-6)


def test_update_leaves_subnormal_floats_representable():
    dqn = small_stack([1])
    dqn.update(random_batch(np.random.default_rng(2), agents=1), np.arange(1))
    tiny = 5e-324
    assert tiny * 1.0 > 0.0


def test_fused_adam_matches_torchs_adam_bit_for_bit():
    gen = torch.Generator().manual_seed(0)
    shapes = [(3, 5, 4), (3, 1, 4)]
    params = [torch.randn(padded(math.prod(s)), generator=gen) for s in shapes]
    grads = [torch.zeros_like(p) for p in params]
    reference = [p.clone().requires_grad_() for p in params]
    ours, torchs = FusedAdam(params, grads, shapes, lr=1e-3), torch.optim.Adam(reference, lr=1e-3)
    for _ in range(20):
        for grad, ref in zip(grads, reference):
            grad.copy_(torch.randn(grad.shape, generator=gen))
            ref.grad = grad.clone()
        ours.step()
        torchs.step()
    for param, ref in zip(params, reference):
        assert torch.equal(param, ref.detach())


def test_fused_adam_refuses_unpadded_tensors():
    with pytest.raises(ValueError, match="must be 1-D of 16 elements, got \\(3, 1, 3\\)"):
        FusedAdam([torch.zeros(3, 1, 3)], [torch.zeros(3, 1, 3)], [(3, 1, 3)], lr=1e-3)


def test_an_agents_update_does_not_depend_on_how_many_agents_share_the_stack():
    """Every agent count, including those whose tensors end in a partial SIMD vector."""
    rng = np.random.default_rng(4)
    batches = [random_batch(rng, agents=7, batch=64, obs_dim=2, goal_dim=2, actions=3) for _ in range(30)]

    def trained(agents):  # Robo's network: 4 inputs, 64 and 32 hidden units, 3 actions
        dqn = DQNStack(agents, 4, 3, (64, 32), 1e-3, 0.99, -np.full(4, 2.0), np.full(4, 2.0))
        for batch in batches:
            dqn.update(Transitions(*(f[agents] for f in batch)), np.arange(len(agents)))
        return dqn.params

    alone = [trained([a]) for a in range(7)]
    together = trained(list(range(7)))
    for a in range(7):
        for mine, shared in zip(alone[a], together):
            assert torch.equal(mine[0], shared[a])


def test_update_does_not_depend_on_what_earlier_updates_left_in_its_scratch_tensors():
    rng = np.random.default_rng(3)
    used = small_stack()
    used.update(random_batch(rng), np.arange(3))
    for agents in (np.array([0, 2]), np.arange(3), np.array([1])):
        fresh = small_stack()  # the same state, scratch tensors never used
        fresh.load_state_dict(used.state_dict())
        batch = Transitions(*(f[agents] for f in random_batch(rng)))
        np.testing.assert_array_equal(used.update(batch, agents).loss, fresh.update(batch, agents).loss)
        assert torch.equal(used.weights, fresh.weights)
