"""A stack of independent DQN agents trained as one batch (paper section 5.2, SPEC section 4).

Agent ``a``'s parameters are slice ``a`` of every tensor; forward passes use batched matrix
products, the loss is the sum of per-agent mean-squared TD errors and Adam is elementwise,
so no agent's numbers depend on another's.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from oymb.buffer import Transitions

RELU_BACKWARD = torch.ops.aten.threshold_backward
"""ReLU's gradient: zero where the ReLU's output is <= 0 (much faster than a boolean mask)."""


def init_layers(sizes: list[int], seed: int) -> list[torch.Tensor]:
    """One agent's weights and biases, initialised as ``torch.nn.Linear`` does."""
    gen = torch.Generator().manual_seed(seed)
    params = []
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
        bound = 1.0 / math.sqrt(fan_in)
        params.append((torch.rand(fan_in, fan_out, generator=gen) * 2 - 1) * bound)
        params.append((torch.rand(1, fan_out, generator=gen) * 2 - 1) * bound)
    return params


def _views(flat: torch.Tensor, like: list[torch.Tensor]) -> list[torch.Tensor]:
    """Views of ``flat`` shaped like ``like``, laid end to end."""
    views, start = [], 0
    for t in like:
        views.append(flat[start : start + t.numel()].view(t.shape))
        start += t.numel()
    return views


class DQNStack:
    """``n`` DQNs with dense ReLU layers, their target networks and one Adam over all of them.

    Inputs are scaled to [-1, 1] by ``low``/``high`` (the observation and goal bounds).
    """

    def __init__(
        self,
        seeds: list[int],
        in_dim: int,
        n_actions: int,
        hidden: tuple[int, ...],
        learning_rate: float,
        gamma: float,
        low: np.ndarray,
        high: np.ndarray,
    ):
        sizes = [in_dim, *hidden, n_actions]
        stacked = [torch.stack(p) for p in zip(*(init_layers(sizes, s) for s in seeds))]
        # every parameter (and its gradient) is a view into one flat tensor: one Adam kernel
        self.flat = torch.cat([p.reshape(-1) for p in stacked])
        self.flat.grad = torch.zeros_like(self.flat)
        self.params = _views(self.flat, stacked)
        self.grads = _views(self.flat.grad, stacked)
        self.target_flat = self.flat.clone()
        self.target = _views(self.target_flat, stacked)
        self.optimizer = torch.optim.Adam([self.flat], lr=learning_rate, fused=True)
        self.gamma = gamma
        self.centre = torch.as_tensor((high + low) / 2, dtype=torch.float32)
        self.half_range = torch.as_tensor((high - low) / 2, dtype=torch.float32)

    @property
    def n_agents(self) -> int:
        return self.params[0].shape[0]

    def _forward(self, params: list[torch.Tensor], x: torch.Tensor) -> torch.Tensor:
        x = (x - self.centre) / self.half_range
        for i in range(0, len(params), 2):
            x = torch.baddbmm(params[i + 1], x, params[i])
            if i + 2 < len(params):
                x = torch.relu(x)
        return x

    def q_values(self, inputs: np.ndarray) -> torch.Tensor:
        """Q-values of each agent for its own inputs, shape (agents, batch, actions)."""
        with torch.no_grad():
            return self._forward(self.params, torch.from_numpy(inputs))

    def update(self, batch: Transitions, agents: np.ndarray) -> np.ndarray:
        """One Adam step on the TD loss of ``agents`` (``batch`` holds their rows, in order).

        Only these agents' networks are computed, so a finished agent costs nothing; the
        others get a zero gradient. The gradient of the mean-squared TD error is written out
        by hand (three dense layers), several times cheaper than autograd at this size.
        Returns each agent's mean-squared TD error (before the step).
        """
        index = torch.from_numpy(np.asarray(agents, np.int64))
        params = [p.index_select(0, index) for p in self.params]
        target_params = [t.index_select(0, index) for t in self.target]
        obs = torch.from_numpy(np.concatenate([batch.obs, batch.goal], axis=-1))
        next_obs = torch.from_numpy(np.concatenate([batch.next_obs, batch.goal], axis=-1))
        action = torch.from_numpy(batch.action).unsqueeze(-1)
        with torch.no_grad():
            next_q = self._forward(target_params, next_obs).max(dim=-1).values
            not_done = 1.0 - torch.from_numpy(batch.terminated)
            target = torch.from_numpy(batch.reward) + self.gamma * not_done * next_q
            inputs, pre = self._activations(params, obs)
            error = pre[-1].gather(-1, action).squeeze(-1) - target
            grad_out = torch.zeros_like(pre[-1]).scatter_(
                -1, action, (error * (2.0 / error.shape[1])).unsqueeze(-1)
            )
            self.flat.grad.zero_()
            for layer in reversed(range(len(pre))):
                weight_grad = torch.bmm(inputs[layer].transpose(1, 2), grad_out)
                self.grads[2 * layer].index_copy_(0, index, weight_grad)
                self.grads[2 * layer + 1].index_copy_(0, index, grad_out.sum(dim=1, keepdim=True))
                if layer > 0:
                    grad_out = torch.bmm(grad_out, params[2 * layer].transpose(1, 2))
                    grad_out = RELU_BACKWARD(grad_out, inputs[layer], 0)
            self.optimizer.step()
        return (error**2).mean(dim=1).numpy()

    def _activations(self, params: list[torch.Tensor], x: torch.Tensor):
        """Each layer's input and pre-activation."""
        inputs, pre = [(x - self.centre) / self.half_range], []
        for i in range(0, len(params), 2):
            pre.append(torch.baddbmm(params[i + 1], inputs[-1], params[i]))
            inputs.append(torch.relu(pre[-1]))
        return inputs, pre

    def sync_target(self, agents: np.ndarray) -> None:
        """Copy the online weights of ``agents`` into their target networks."""
        index = torch.from_numpy(np.asarray(agents, np.int64))
        for target, online in zip(self.target, self.params):
            target[index] = online[index]

    def state_dict(self) -> dict:
        return {
            "params": self.flat.clone(),
            "target": self.target_flat.clone(),
            "optimizer": self.optimizer.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.flat.copy_(state["params"])
        self.target_flat.copy_(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
