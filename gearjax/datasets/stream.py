"""Batches of a dataset spec computed on the fly, with no store: `stream`.

Sample g of the stream is sample g of the store `generate` writes from the same spec,
bit for bit: the same `simulate_samples` (the same method, solver programs and keys; a
sample always runs in the same lane of its block, whatever the batch, as in a chunk), the
same float32 rounding and validity rule. The batches are the reader's (`iter_batches`):
"signals" (b, channel, time) float32 and the labels.
"""
from __future__ import annotations

from typing import Iterator, Optional

import numpy as np

from .. import _checks
from .reader import str_labels
from .runner import _segments, simulate_samples
from .spec import DatasetSpec

__all__ = ["stream"]


def stream(spec: DatasetSpec, batch_size: int, start: int = 0, stop: Optional[int] = None,
           include_invalid: bool = False, as_jax: bool = False) -> Iterator[dict]:
    """Batches of the samples [start, stop) of `spec` (stop None: the spec's n_samples), in
    order, computed as they are asked for.

    Each batch: "signals" (b, channel, time) float32 and the labels of `iter_batches`
    (sample, preset, grade, speed_rps, load_nm, draw, seed, valid and the spec's optional
    axes). batch_size: samples simulated per batch (>= 1); with include_invalid False (the
    default) the invalid samples of a batch are dropped, so a batch may be shorter. as_jax:
    "signals" as a jax array on JAX's default device (the training process's GPU when there
    is one), labels as numpy.
    """
    if not isinstance(spec, DatasetSpec):
        raise TypeError(f"spec must be a DatasetSpec (gearjax.datasets.load_spec), got {type(spec).__name__}")
    n = spec.n_samples
    _checks.integer("batch_size", batch_size, 1, None)
    start = _checks.integer("start", start, 0, n - 1)
    stop = n if stop is None else _checks.integer("stop", stop, start + 1, n)
    _checks.flag("include_invalid", include_invalid)
    _checks.flag("as_jax", as_jax)
    return _batches(spec, batch_size, start, stop, include_invalid, as_jax)


def _batches(spec, batch_size, start, stop, include_invalid, as_jax):
    for a in range(start, stop, batch_size):
        b = min(stop, a + batch_size)
        parts = [simulate_samples(spec, range(s, e)) for s, e in _segments(spec, a, b)]
        y = np.concatenate([p[0] for p in parts]).astype(np.float32)        # the store's dtype
        valid = np.concatenate([p[1] for p in parts])
        lab = str_labels(spec.labels(np.arange(a, b)))
        lab["seed"] = np.full(b - a, spec.seed, dtype=np.int64)
        lab["valid"] = valid
        keep = slice(None) if include_invalid else np.flatnonzero(valid)
        batch = {"signals": y[keep], **{k: v[keep] for k, v in lab.items()}}
        if as_jax:
            import jax.numpy as jnp

            batch["signals"] = jnp.asarray(batch["signals"])
        yield batch
