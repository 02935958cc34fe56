"""The key contract: every random draw is a function of (seed, global index) only.

Draw i of a run with seed s uses `fold_in(key(s), i)`; stage j of a train folds in j
again. A dataset sample, a `Simulator.simulate` draw and a calibration draw with the
same (seed, index) see the same profile errors, whatever the batch or chunk size.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from . import _checks

__all__ = ["draw_keys", "stage_keys", "check_seed"]

SEED_MAX = 2**32 - 1


def check_seed(seed, name: str = "seed") -> int:
    """A seed in [0, 2^32 - 1] (the range of jax.random.key)."""
    return _checks.integer(name, seed, 0, SEED_MAX)


def draw_keys(seed: int, indices) -> jax.Array:
    """Typed keys (len(indices),): fold_in(key(seed), i) for each global index i."""
    root = jax.random.key(check_seed(seed))
    return jax.vmap(lambda i: jax.random.fold_in(root, i))(jnp.asarray(indices))


def stage_keys(keys: jax.Array, stage: int) -> jax.Array:
    """Keys of train stage j: fold_in(key, j) for each key."""
    return jax.vmap(lambda k: jax.random.fold_in(k, stage))(keys)
