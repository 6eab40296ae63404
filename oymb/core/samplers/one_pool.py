"""The box with its guaranteed share from one success pool only, the rest uniform: the draw of
the variants that take the box apart (``oymb-real``, ``oymb-her``)."""

from __future__ import annotations

import numpy as np

from oymb.core.box import guaranteed
from oymb.core.buffer import HER, REAL, HerReplayMemory
from oymb.core.sampler import Draw, from_pools, pool_positions

POOLS = {"real": REAL, "relabelled": HER}


def draw_from(memory: HerReplayMemory, pool: str, lam: np.ndarray, uniforms: np.ndarray,
              agents: np.ndarray) -> Draw:
    """``oymb.core.sampler.draw``, the other pool counted empty: round(B lambda) tuples from
    ``pool`` (``"real"``: at most its size, the rest uniform; ``"relabelled"``: with replacement,
    none while it is empty)."""
    rows = np.asarray(agents)
    counts = {kind: memory.count[kind][rows] if kind == POOLS[pool] else 0 for kind in (REAL, HER)}
    n_real, n_relabelled, n_rest = guaranteed(lam, uniforms.shape[1], counts[REAL], counts[HER])
    n_real, n_relabelled = np.broadcast_to(n_real, len(rows)), np.broadcast_to(n_relabelled, len(rows))
    is_real, is_relabelled = pool_positions(n_real, n_relabelled, uniforms.shape[1])
    indices = np.floor(uniforms * memory.size[rows][:, None]).astype(np.int64)
    indices = from_pools(memory, indices, uniforms, rows, is_real, is_relabelled)
    return Draw(indices, np.asarray(n_real), np.asarray(n_relabelled), np.asarray(n_rest))
