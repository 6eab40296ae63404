"""A stack of independent DQN agents trained as one batch (paper section 4.2;
docs/design.md, "DQN settings" and "Lockstep training").

Agent ``a``'s parameters are slice ``a`` of every tensor; forward passes use batched matrix
products, the loss is the sum of per-agent mean-squared TD errors and Adam is elementwise,
so no agent's numbers depend on another's.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from typing import NamedTuple

import numpy as np
import torch

from oymb.core.buffer import Transitions
from oymb.core.checks import LOSSES

RELU_BACKWARD = torch.ops.aten.threshold_backward
"""ReLU's gradient: zero where the ReLU's output is <= 0 (much faster than a boolean mask)."""

TARGET, ONLINE = 0, 1
"""Rows of each parameter block: the target network, then the online network (so the online
rows and the padding after them are one stretch of memory for Adam)."""

ALIGN = 16
"""Each tensor Adam sees is padded to a multiple of this many elements (see ``FusedAdam``)."""


@contextmanager
def denormals_flushed():
    """Inside the block, this thread flushes denormal (subnormal) floats to zero.

    Adam's first moments of units that stop getting a gradient decay through the denormal
    range, where CPU arithmetic is many times slower. The setting is the thread's (it also
    governs Python's floats), so it is restored on leaving.
    """
    tiny = 5e-324
    was_on = tiny * 1.0 == 0.0
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(was_on)


def init_layers(sizes: list[int], seed: int) -> list[torch.Tensor]:
    """One agent's weights and biases, initialised as ``torch.nn.Linear`` does."""
    gen = torch.Generator().manual_seed(seed)
    params = []
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
        bound = 1.0 / math.sqrt(fan_in)
        params.append((torch.rand(fan_in, fan_out, generator=gen) * 2 - 1) * bound)
        params.append((torch.rand(1, fan_out, generator=gen) * 2 - 1) * bound)
    return params


def padded(size: int) -> int:
    """``size`` rounded up to a multiple of ``ALIGN``."""
    return -(-size // ALIGN) * ALIGN


def _views(flat: torch.Tensor, shapes: list[tuple[int, ...]]) -> list[torch.Tensor]:
    """Views of ``flat`` with ``shapes``, laid end to end."""
    views, start = [], 0
    for shape in shapes:
        size = math.prod(shape)
        views.append(flat[start : start + size].view(shape))
        start += size
    return views


def _padded_views(flat: torch.Tensor, sizes: list[int]) -> list[torch.Tensor]:
    """1-D views of ``flat`` of ``padded(size)`` elements each, laid end to end."""
    return _views(flat, [(padded(size),) for size in sizes])


class FusedAdam:
    """Adam (torch's fused CPU kernel) over fixed parameters and their fixed gradient tensors.

    The same arithmetic as ``torch.optim.Adam(params, lr, fused=True)``, bit for bit, without
    its per-step Python bookkeeping, which costs as much as the arithmetic here. The moment
    estimates are flat tensors, one view per parameter; one step count serves them all.

    ``params`` and ``grads`` are 1-D, each ``padded(prod(shape))`` long for its entry of
    ``shapes`` (agents first): the kernel does a tensor's last (length mod SIMD width)
    elements in scalar code that rounds differently, so without padding which agents land
    there, and so their numbers, would depend on how many agents share the stack. Padding
    elements have zero gradients and so never move.
    """

    def __init__(self, params: list[torch.Tensor], grads: list[torch.Tensor],
                 shapes: list[tuple[int, ...]], lr: float, betas: tuple[float, float] = (0.9, 0.999),
                 eps: float = 1e-8):
        sizes = [math.prod(shape) for shape in shapes]
        for param, grad, size in zip(params, grads, sizes, strict=True):
            if param.shape != (padded(size),) or grad.shape != param.shape:
                raise ValueError(f"params and grads must be 1-D of {padded(size)} elements, got "
                                 f"{tuple(param.shape)} and {tuple(grad.shape)}")
        self.params, self.grads = params, grads
        self.lr, self.betas, self.eps = lr, betas, eps
        self.moments = torch.zeros(2, sum(padded(size) for size in sizes))
        self._exp_avgs = _padded_views(self.moments[0], sizes)
        self._exp_avg_sqs = _padded_views(self.moments[1], sizes)
        self.exp_avgs = [m[:size].view(shape) for m, size, shape in zip(self._exp_avgs, sizes, shapes)]
        self.exp_avg_sqs = [m[:size].view(shape) for m, size, shape in zip(self._exp_avg_sqs, sizes, shapes)]
        self.steps = torch.zeros((), dtype=torch.float32)

    def step(self) -> None:
        self.steps.add_(1)
        torch._fused_adam_(
            self.params, self.grads, self._exp_avgs, self._exp_avg_sqs, [], [self.steps] * len(self.params),
            amsgrad=False, lr=self.lr, beta1=self.betas[0], beta2=self.betas[1], weight_decay=0.0,
            eps=self.eps, maximize=False,
        )

    def zero_moments(self, index: torch.Tensor) -> None:
        """Zero the moment estimates of rows ``index`` (the first axis) of every parameter."""
        for exp_avg, exp_avg_sq in zip(self.exp_avgs, self.exp_avg_sqs):
            exp_avg[index] = 0.0
            exp_avg_sq[index] = 0.0

    def state_dict(self) -> dict:
        return {"moments": self.moments.clone(), "steps": self.steps.clone()}

    def load_state_dict(self, state: dict) -> None:
        self.moments.copy_(state["moments"])
        self.steps.copy_(state["steps"])


class Update(NamedTuple):
    """What one update computed, before its Adam step."""

    loss: np.ndarray
    """Each agent's loss: the (importance-weighted) mean of its squared TD errors (or their Huber
    losses)."""
    errors: np.ndarray
    """Each tuple's TD error, (agents, batch)."""


class DQNStack:
    """``n`` DQNs with dense ReLU layers, their target networks and one Adam over all of them.

    Each parameter is a block of shape (2, agents, ...): row ``TARGET`` holds the target
    networks, row ``ONLINE`` the online networks, so one batched product per layer runs both
    forward passes; each block is followed by the padding ``FusedAdam`` needs. Inputs are
    scaled to [-1, 1] by ``low``/``high`` (the observation and goal bounds).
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
        loss: str = "squared",
        max_grad_norm: float | None = None,
    ):
        """``loss``: one of ``LOSSES``; ``max_grad_norm``: each agent's gradient is clipped to this
        norm before Adam's step, as ``torch.nn.utils.clip_grad_norm_`` clips one network's."""
        if loss not in LOSSES:
            raise ValueError(f"loss must be one of {LOSSES}, got {loss!r}")
        self.loss, self.max_grad_norm = loss, max_grad_norm
        sizes = [in_dim, *hidden, n_actions]
        stacked = [torch.stack(p) for p in zip(*(init_layers(sizes, s) for s in seeds))]
        shapes = [tuple(p.shape) for p in stacked]
        # per parameter: target rows, online rows, then padding up to a multiple of ALIGN
        self.weights = torch.cat([
            torch.cat([p.reshape(-1), p.reshape(-1), p.new_zeros(padded(p.numel()) - p.numel())])
            for p in stacked
        ])
        spans = _views(self.weights, [(p.numel() + padded(p.numel()),) for p in stacked])
        self.blocks = [span[: 2 * p.numel()].view(2, *p.shape) for span, p in zip(spans, stacked)]
        self.params = [block[ONLINE] for block in self.blocks]
        self.target = [block[TARGET] for block in self.blocks]
        self.grad_flat = torch.zeros(sum(padded(p.numel()) for p in stacked))
        padded_grads = _padded_views(self.grad_flat, [p.numel() for p in stacked])
        self.grads = [g[: p.numel()].view(p.shape) for g, p in zip(padded_grads, stacked)]
        self.optimizer = FusedAdam([span[p.numel():] for span, p in zip(spans, stacked)], padded_grads,
                                   shapes, lr=learning_rate)
        self._both = [b.view(-1, *b.shape[2:]) for b in self.blocks]  # see update
        self.gamma = np.float32(gamma)
        self.n_actions = n_actions
        self.centre = ((high + low) / 2).astype(np.float32)
        self.half_range = ((high - low) / 2).astype(np.float32)
        self._tiles: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._buffers: dict[str, torch.Tensor] = {}

    @property
    def n_agents(self) -> int:
        return self.params[0].shape[0]

    def _scaled(self, x: np.ndarray) -> torch.Tensor:
        """``x`` (contiguous float32, modified in place) scaled to [-1, 1], as a tensor sharing
        its memory."""
        flat = x.reshape(-1)
        centre, half_range = self._tiled(flat.size // self.centre.size)
        np.subtract(flat, centre, out=flat)
        np.divide(flat, half_range, out=flat)
        return torch.from_numpy(x)

    def _tiled(self, rows: int) -> tuple[np.ndarray, np.ndarray]:
        """``centre`` and ``half_range`` repeated for ``rows`` inputs: elementwise operations on
        whole arrays are several times faster than broadcasting over a short last axis."""
        if rows not in self._tiles:
            self._tiles[rows] = (np.tile(self.centre, rows), np.tile(self.half_range, rows))
        return self._tiles[rows]

    def _buffer(self, name: str, shape: tuple[int, ...]) -> torch.Tensor:
        """A reused scratch tensor: the update's large temporaries would otherwise be fresh
        allocations, which glibc serves with fresh (page-faulting) memory every step."""
        buffer = self._buffers.get(name)
        if buffer is None or buffer.shape != shape:
            buffer = self._buffers[name] = torch.empty(shape)
        return buffer

    @staticmethod
    def _layers(params: list[torch.Tensor], x: torch.Tensor, outs: list[torch.Tensor] | None = None):
        """Each layer's input (the scaled ``x``, then the ReLU outputs) and the Q-values;
        layer i's output goes to ``outs[i]`` if given."""
        inputs = [x]
        for i in range(0, len(params), 2):
            out = torch.bmm(inputs[-1], params[i], out=None if outs is None else outs[i // 2])
            out.add_(params[i + 1])
            if i + 2 == len(params):
                return inputs, out
            inputs.append(out.relu_())

    def q_values(self, inputs: np.ndarray) -> np.ndarray:
        """Q-values of each agent for its own inputs (agents, batch, features): (agents, batch,
        actions). ``inputs`` must be float32; it is scaled in place."""
        return self._layers(self.params, self._scaled(inputs))[1].numpy()

    @denormals_flushed()
    def update(self, batch: Transitions, agents: np.ndarray, weights: np.ndarray | None = None) -> Update:
        """One Adam step on the TD loss of ``agents`` (distinct, ascending; ``batch`` holds their
        rows, in order), each tuple's squared error weighted by ``weights`` (agents, batch;
        None: all 1, the plain mean).

        Only these agents' networks are computed, so a finished agent costs nothing; the
        others get a zero gradient. The gradient of the loss is written out by hand (dense
        layers), several times cheaper than autograd at this size. Denormal floats are flushed
        to zero during the update. Returns each agent's loss and each tuple's TD error (before
        the step).
        """
        k, batch_size = batch.action.shape
        every = k == self.n_agents
        index = None if every else torch.from_numpy(np.asarray(agents, np.int64))
        # each parameter's online rows, then its target rows, of these agents
        both = self._both if every else [
            torch.index_select(b, 1, index, out=self._buffer(f"block{i}", (2, k, *b.shape[2:])))
            .view(2 * k, *b.shape[2:])
            for i, b in enumerate(self.blocks)
        ]
        outs = [self._buffer(f"out{i}", (2 * k, batch_size, w.shape[-1])) for i, w in enumerate(both[::2])]
        inputs, q = self._layers(both, self._scaled(self._stack_inputs(batch)), outs)
        error, grad_out = self._td_error(q.numpy(), batch, weights)
        if not every:
            self.grad_flat.zero_()
        online = slice(ONLINE * k, (ONLINE + 1) * k)
        for layer in reversed(range(len(inputs))):
            layer_in = inputs[layer][online]
            w, b = 2 * layer, 2 * layer + 1
            # with every agent in the batch, gradients are written straight into place
            w_grad = torch.bmm(layer_in.transpose(1, 2), grad_out, out=self.grads[w] if every else None)
            b_grad = torch.sum(grad_out, dim=1, keepdim=True, out=self.grads[b] if every else None)
            if not every:
                self.grads[w].index_copy_(0, index, w_grad)
                self.grads[b].index_copy_(0, index, b_grad)
            if layer > 0:
                grad_in = self._buffer(f"grad{layer}", layer_in.shape)
                grad_out = torch.bmm(grad_out, both[w][online].transpose(1, 2), out=grad_in)
                grad_out = RELU_BACKWARD.grad_input(grad_out, layer_in, 0, grad_input=grad_in)
        if self.max_grad_norm is not None:
            self._clip_gradients()
        self.optimizer.step()
        if self.loss == "huber":
            size = np.abs(error)
            per_tuple = np.where(size < 1.0, np.float32(0.5) * error * error, size - np.float32(0.5))
            return Update((per_tuple if weights is None else weights * per_tuple).mean(axis=1), error)
        weighted = error if weights is None else weights * error
        return Update(np.einsum("ij,ij->i", weighted, error) / batch_size, error)

    def _clip_gradients(self) -> None:
        """Scale each agent's gradient (all its layers together) to norm at most ``max_grad_norm``,
        with ``clip_grad_norm_``'s coefficient max_norm / (norm + 1e-6), clamped at 1."""
        squares = sum(g.reshape(g.shape[0], -1).pow(2).sum(dim=1) for g in self.grads)
        coefficient = torch.clamp(self.max_grad_norm / (squares.sqrt() + 1e-6), max=1.0)
        for g in self.grads:
            g.mul_(coefficient.view(-1, *([1] * (g.dim() - 1))))

    def _td_error(self, q: np.ndarray, batch: Transitions, weights: np.ndarray | None = None
                  ) -> tuple[np.ndarray, torch.Tensor]:
        """TD errors Q(s, a) - (r + gamma (1 - terminated) max_a' Q_target(s', a')), (agents,
        batch), and the gradient of the loss, mean(w * error^2), with respect to the online
        Q-values.

        ``q`` holds the target network's Q-values of ``s'`` and the online ones of ``s``, in the
        blocks' row order (``TARGET``, ``ONLINE``). Written
        in numpy over single action columns: several times faster than torch's or numpy's
        reductions over a last axis this short.
        """
        k, batch_size = batch.action.shape
        online, target = q[ONLINE * k : (ONLINE + 1) * k], q[TARGET * k : (TARGET + 1) * k]
        next_q = target[..., 0].copy()
        for a in range(1, self.n_actions):
            np.maximum(next_q, target[..., a], out=next_q)
        td_target = batch.reward + self.gamma * (1.0 - batch.terminated) * next_q
        chosen = np.arange(k * batch_size) * self.n_actions + batch.action.reshape(-1)
        error = np.take(online.reshape(-1), chosen).reshape(k, batch_size) - td_target
        grad_out = np.zeros(online.shape, np.float32)
        if self.loss == "huber":  # d/dx of the smooth L1 loss's mean: clip(x, -1, 1) / B
            clipped = np.clip(error, -1.0, 1.0)
            scaled = clipped if weights is None else weights * clipped
            grad_out.reshape(-1)[chosen] = (scaled * np.float32(1.0 / batch_size)).reshape(-1)
            return error, torch.from_numpy(grad_out)
        scaled = error if weights is None else weights * error
        grad_out.reshape(-1)[chosen] = (scaled * np.float32(2.0 / batch_size)).reshape(-1)
        return error, torch.from_numpy(grad_out)

    def _stack_inputs(self, batch: Transitions) -> np.ndarray:
        """(2 x agents, batch, features): [s', g] for the target pass and [s, g] for the online
        pass, in the blocks' row order."""
        obs, goal, next_obs = (torch.from_numpy(f) for f in (batch.obs, batch.goal, batch.next_obs))
        stacked = self._buffer("inputs", (2, *obs.shape[:-1], obs.shape[-1] + goal.shape[-1]))
        torch.cat([obs, goal], dim=-1, out=stacked[ONLINE])
        torch.cat([next_obs, goal], dim=-1, out=stacked[TARGET])
        return stacked.numpy().reshape(-1, *stacked.shape[2:])

    def sync_target(self, agents: np.ndarray, tau: float = 1.0) -> None:
        """Move the target networks of ``agents`` to their online weights: a copy at ``tau`` 1,
        else Polyak's average tau * online + (1 - tau) * target (Stable-Baselines3's ``tau``)."""
        index = torch.from_numpy(np.asarray(agents, np.int64))
        for target, online in zip(self.target, self.params):
            if tau == 1.0:
                target[index] = online[index]
            else:
                target[index] = tau * online[index] + (1.0 - tau) * target[index]

    def freeze(self, agents: np.ndarray) -> None:
        """Stop Adam moving the online weights of ``agents`` (they get zero gradients from now
        on): with their moment estimates zeroed, Adam's step for them is exactly zero."""
        self.optimizer.zero_moments(torch.from_numpy(np.asarray(agents, np.int64)))

    def state_dict(self) -> dict:
        return {"weights": self.weights.clone(), "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.weights.copy_(state["weights"])
        self.optimizer.load_state_dict(state["optimizer"])
