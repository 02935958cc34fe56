"""Shared numerics: periodic linear interpolation of tables, and the one-sided rFFT
power weights (Parseval) used by every band RMS."""
from __future__ import annotations

import jax.numpy as jnp
import numpy as np

__all__ = ["periodic_interp", "rfft_power_weights", "wrap", "wrap_index", "wrap_int"]


def wrap(x, period):
    """x modulo period (float), in [0, period] (the ends within round-off), by
    x - period floor(x / period): XLA's float remainder is a scalar libm fmod per element
    on CPU, this form vectorises (docs/performance.md). Its derivative in x is 1, as the
    remainder's."""
    return x - period * jnp.floor(x / period)


def wrap_index(i, n: int):
    """An integer index in [-n, 2n) (a floor of `wrap`'s result, or that plus one) into
    [0, n), without the integer remainder."""
    return jnp.where(i < 0, i + n, jnp.where(i >= n, i - n, i))


def wrap_int(x, n: int):
    """An integer-valued float array x (e.g. a mesh count) modulo n as int32 indices in
    [0, n): `wrap`, then `wrap_index` for the ends that round-off puts at n."""
    return wrap_index(wrap(x, float(n)).astype(jnp.int32), n)


def periodic_interp(values, u):
    """Linear interpolation of a periodic table at fractional index u (any real array).

    values: (..., n) samples at integer indices 0..n-1 (period n); u: positions in index
    units. Returns values at u, one gather pair per point (differentiable in both)."""
    n = values.shape[-1]
    u = wrap(u, float(n))
    fl = jnp.floor(u)
    i = wrap_index(fl.astype(jnp.int32), n)
    w = u - fl
    return (1.0 - w) * values[..., i] + w * values[..., wrap_index(i + 1, n)]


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
