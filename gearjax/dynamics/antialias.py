"""Anti-aliased output: `Simulator(oversample=q)`.

The simulated accelerations are point values of a signal with content far above the
output Nyquist frequency (mesh harmonics driven through modes up to ~270 kHz), so a plain
sample at fs folds them onto the order grid (docs/calibration.md, "PHM09 spectrum:
orders": at 20 kHz the folded lines of PHM09 outgrow the mesh orders). A measuring
system low-passes before it samples. With `oversample=q` the simulation runs on a grid q
times finer and the acceleration channels pass a linear-phase FIR low-pass evaluated at
the output samples only (a polyphase decimation):

    y[k] = sum_j h_j a(t_k - H/fs + j/(q fs)),  j = 0 .. 2 H q,

h a Kaiser-windowed sinc (Kaiser 1974; `scipy.signal.firwin`): cut-off 0.45 fs,
beta = 0.1102 (A - 8.7) for A = 80 dB stopband attenuation, 2 H q + 1 taps with H = 25
output periods per side, which by Kaiser's length formula N = (A - 7.95) / (14.36 df)
(df = 0.1 fs / (q fs): the band 0.4-0.5 fs) gives 80 dB from 0.5 fs on (the formula's
approximation: 79.0-79.2 dB achieved for q = 2..8) and passes 0-0.4 fs within 1.1e-4
(tests/test_antialias.py). The filter is centred (no delay), so the
fine grid extends H output periods before the first and after the last kept sample; the
settling lead must be at least H / fs. Channels other than accelerations (speeds, mesh
force, DTE, tach) are model states, taken at the output instants unfiltered.
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["HALF_PERIODS", "STOPBAND_DB", "fir_taps", "decimate_centred", "fine_grid"]

HALF_PERIODS = 25          # H: the filter's half-length in output periods
STOPBAND_DB = 80.0
CUTOFF = 0.45              # of the output rate fs


@functools.lru_cache(maxsize=32)
def _taps(q: int) -> tuple:
    from scipy.signal import firwin

    beta = 0.1102 * (STOPBAND_DB - 8.7)                   # Kaiser 1974, A > 50 dB
    h = firwin(2 * HALF_PERIODS * q + 1, 2.0 * CUTOFF / q, window=("kaiser", beta), fs=2.0)   # of the fine Nyquist
    return tuple(float(v) for v in h / np.sum(h))          # unit DC gain


def fir_taps(q: int) -> np.ndarray:
    """The low-pass of decimation by q: (2 H q + 1,) taps (DC gain 1)."""
    return np.asarray(_taps(int(q)))


def fine_grid(n_lead: int, n_out: int, q: int) -> tuple[int, int]:
    """(first fine sample, fine samples) covering output samples n_lead .. n_lead + n_out - 1
    and the filter's reach H periods to each side."""
    if q == 1:
        return n_lead, n_out
    return n_lead * q - HALF_PERIODS * q, (n_out - 1) * q + 2 * HALF_PERIODS * q + 1


def decimate_centred(y, q: int, filtered, n_out: int):
    """(..., n_ch, T_fine) fine-grid channels -> (..., n_ch, n_out): channel c filtered by
    `fir_taps(q)` where filtered[c], else sampled at the output instants."""
    if q == 1:
        return y
    taps = jnp.asarray(fir_taps(q), y.dtype)
    lead, (n_ch, T) = y.shape[:-2], y.shape[-2:]
    if T != (n_out - 1) * q + taps.size:
        raise ValueError(f"{T} fine samples do not cover {n_out} outputs at oversample = {q} (see fine_grid)")
    conv = jax.lax.conv_general_dilated(y.reshape((-1, 1, T)), taps[None, None, :], window_strides=(q,),
                                        padding="VALID", precision=jax.lax.Precision.HIGHEST)
    conv = conv.reshape(lead + (n_ch, n_out))
    if all(filtered):
        return conv
    point = y[..., HALF_PERIODS * q::q][..., :n_out]
    return jnp.where(jnp.asarray(np.asarray(filtered, bool))[:, None], conv, point)


def check_oversample(q, fs_hz: float, n_lead=None) -> int:
    """Validate `oversample` (1..64) and, given n_lead [output samples], the lead it needs;
    returns q."""
    from .. import _checks

    q = _checks.integer("oversample", q, 1, 64)
    if q > 1 and n_lead is not None and n_lead < HALF_PERIODS:
        raise ValueError(f"settle_s = {n_lead / fs_hz:g} s is outside its valid range with oversample = {q}: "
                         f"[{HALF_PERIODS / fs_hz:g}, inf) s (the anti-alias filter reaches {HALF_PERIODS} "
                         f"output periods before the first sample)")
    if q > 1 and q * fs_hz > 1e8:
        raise ValueError(f"oversample = {q} is outside its valid range at fs_hz = {fs_hz:g}: "
                         f"[1, {max(1, int(1e8 // fs_hz))}] (fine grid above 100 MHz)")
    return q
