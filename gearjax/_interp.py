"""Shared numerics: periodic linear interpolation of tables, and the one-sided rFFT
power weights (Parseval) used by every band RMS."""
from __future__ import annotations

import jax.numpy as jnp
import numpy as np

__all__ = ["periodic_interp", "rfft_power_weights"]


def periodic_interp(values, u):
    """Linear interpolation of a periodic table at fractional index u (any real array).

    values: (..., n) samples at integer indices 0..n-1 (period n); u: positions in index
    units. Returns values at u, one gather pair per point (differentiable in both)."""
    n = values.shape[-1]
    fl = jnp.floor(u)
    i = fl.astype(jnp.int32) % n
    w = u - fl
    return (1.0 - w) * values[..., i] + w * values[..., (i + 1) % n]


def rfft_power_weights(n: int, fs: float, band=None, dc: float = 1.0) -> np.ndarray:
    """Weights w_f of |rfft(x)|^2 with sum_f w_f |X_f|^2 / n^2 = mean(x^2) (one-sided
    spectrum: 2 for interior bins, 1 at DC and at Nyquist for even n).

    band: optional (lo, hi) [Hz], bins outside get 0; dc: weight of the DC bin (0 to
    exclude the mean)."""
    f = np.fft.rfftfreq(n, 1.0 / fs)
    w = np.full(f.size, 2.0)
    w[0] = dc
    if n % 2 == 0:
        w[-1] = 1.0
    if band is not None:
        lo, hi = band
        w = np.where((f >= lo) & (f <= hi), w, 0.0)
    return w
