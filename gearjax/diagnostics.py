"""Gear condition indicators from the time-synchronous average (TSA).

The chain of a gear-diagnosis study (Stewart 1977; McFadden 1987; Zakrajsek, Townsend &
Decker 1993; Randall 2011, ch. 5):

1. **TSA**: the signal resampled to uniform angle of the gear's shaft (a tachometer
   pulse train or the known speed, `gearjax.signals.angular_resample`) and averaged over
   whole revolutions; asynchronous content drops as 1/sqrt(revolutions).
2. **Regular signal**: the TSA's mesh harmonics h z (h = 1..n_harmonics, z = teeth of the
   gear on that shaft: orders of its shaft) and their first `sidebands` shaft-order
   sidebands (Stewart's regular meshing components).
3. **Difference signal** d = TSA - regular signal (Stewart 1977; Zakrajsek 1993 Sec.
   "FM4": the TSA with the mesh harmonics and their first-order sidebands removed).
4. **Indicators** (every one Pearson-normalised, i.e. on the mean-removed signal, so a
   sine gives kurtosis 1.5 and Gaussian noise 3):
   - rms: RMS of d;
   - kurtosis: m4 / m2^2 of d, which is FM4 (Stewart 1977; Zakrajsek 1993 Eq. 2:
     FM4 = N sum (d_i - dbar)^4 / (sum (d_i - dbar)^2)^2);
   - fm0 = peak-to-peak(TSA) / sum_h A_h, A_h the 0-peak amplitudes of the mesh
     harmonics in the TSA's order spectrum (Stewart 1977; Zakrajsek 1993 Eq. 1);
   - envelope_rms, envelope_kurtosis: RMS (mean included) and kurtosis (mean removed)
     of the envelope |d + i H[d]| of the difference signal, H the Hilbert transform
     (computed exactly for the periodic TSA by the one-sided FFT; Randall 2011 Sec. 3.3.2).

NumPy functions take and return float64 arrays and floats; the `*_jnp` versions are the
same formulas in JAX (differentiable; used where gradients matter, e.g. a severity or a
chain parameter fitted to measured indicators). `resample_constant_speed_jnp` is a
differentiable linear-interpolation resampler for constant speed.

References:
- Stewart, R. M. (1977). Some useful data analysis techniques for gearbox diagnostics.
  Report MHM/R/10/77, ISVR, University of Southampton.
- McFadden, P. D. (1987). Examination of a technique for the early detection of failure
  in gears by signal processing of the time domain average of the meshing vibration.
  Mech. Syst. Signal Process. 1(2), 173-183.
- Zakrajsek, J. J., Townsend, D. P., Decker, H. J. (1993). An analysis of gear fault
  detection methods as applied to pitting fatigue failure data. NASA TM-105950.
- Randall, R. B. (2011). Vibration-based Condition Monitoring. Wiley.
"""
from __future__ import annotations

import math
from typing import Optional

import jax.numpy as jnp
import numpy as np

from . import _checks
from . import signals as S

__all__ = ["time_synchronous_average", "regular_mask", "difference_signal", "envelope", "condition_indicators",
           "indicators_of_tsa", "INDICATORS", "tsa_jnp", "difference_signal_jnp", "kurtosis_jnp", "envelope_jnp",
           "fm0_jnp", "indicators_of_tsa_jnp", "resample_constant_speed_jnp"]

#: names of the indicators, in the order `indicators_of_tsa` returns them
INDICATORS = ("rms", "kurtosis", "fm0", "fm4", "envelope_rms", "envelope_kurtosis")


# ---------------------------------------------------------------------- numpy
def time_synchronous_average(x, fs_hz, *, speed_rps=None, tach=None, pulses_per_rev: int = 1,
                             samples_per_rev: int = 1024, shaft_ratio: float = 1.0) -> np.ndarray:
    """TSA (one revolution, `samples_per_rev` points) of x (sampled at fs_hz [Hz]) over the
    revolutions of a shaft turning at shaft_ratio x the reference (tach / speed_rps)
    shaft's speed: e.g. 17 / 38 for the output gear of a 17:38 pair measured with an
    input-shaft tach. Give speed_rps (the reference shaft's speed [rps], constant or per
    sample) or tach (its pulse train, `pulses_per_rev` rising edges per revolution)."""
    ratio = _checks.number("shaft_ratio", shaft_ratio, 0.0, 1e4, lo_open=True)
    spr = _checks.integer("samples_per_rev", samples_per_rev, 8, 1_000_000)
    if tach is not None:
        if speed_rps is not None:
            raise ValueError("give one of speed_rps or tach, not both")
        ppr = _checks.integer("pulses_per_rev", pulses_per_rev, 1, 100_000)
        if ratio == 1.0:
            r = S.angular_resample(x, fs_hz, tach=tach, pulses_per_rev=ppr, samples_per_rev=spr)
            return S.tsa(r.x, spr)
        edges = S.tach_edges(np.asarray(tach, np.float64), float(fs_hz))
        if edges.size < 2:
            raise ValueError(f"tach has {edges.size} rising edges; need at least 2")
        n = np.asarray(x).size
        t = np.arange(n) / float(fs_hz)
        ang = np.interp(t, edges, np.arange(edges.size) / ppr)        # reference revolutions
        speed = np.gradient(ang, t)
        speed = np.where(speed > 0, speed, np.max(speed))
        r = S.angular_resample(np.asarray(x, np.float64)[(t >= edges[0]) & (t <= edges[-1])], fs_hz,
                               speed_rps=speed[(t >= edges[0]) & (t <= edges[-1])] * ratio, samples_per_rev=spr)
        return S.tsa(r.x, spr)
    if speed_rps is None:
        raise ValueError("give speed_rps (the reference shaft's speed [rps]) or tach")
    sp = np.asarray(speed_rps, np.float64) * ratio
    r = S.angular_resample(x, fs_hz, speed_rps=sp if sp.ndim else float(sp), samples_per_rev=spr)
    return S.tsa(r.x, spr)


def _n_harmonics_max(n: int, mesh_order: int, sidebands: int) -> int:
    return max(0, (n // 2 - sidebands) // mesh_order)


def regular_mask(n: int, mesh_order: int, n_harmonics: Optional[int] = None, sidebands: int = 1) -> np.ndarray:
    """Boolean mask of the rFFT bins (orders 0..n/2 of a one-revolution TSA of n points)
    that the regular signal keeps: the mean, mesh harmonics h mesh_order and their
    +-1..sidebands orders (n_harmonics None: every harmonic below the Nyquist order)."""
    mo = _checks.integer("mesh_order", mesh_order, 1, None)
    sb = _checks.integer("sidebands", sidebands, 0, mo // 2)
    nh_max = _n_harmonics_max(n, mo, sb)
    nh = nh_max if n_harmonics is None else _checks.integer("n_harmonics", n_harmonics, 1, max(nh_max, 1))
    if nh_max < 1:
        raise ValueError(f"mesh_order = {mo} is outside its valid range [1, {(n // 2 - sb)}] for a TSA of {n} points")
    keep = np.zeros(n // 2 + 1, bool)
    keep[0] = True
    for h in range(1, nh + 1):
        keep[h * mo - sb: min(h * mo + sb, n // 2) + 1] = True
    return keep


def difference_signal(tsa, mesh_order: int, n_harmonics: Optional[int] = None, sidebands: int = 1) -> np.ndarray:
    """d = TSA - regular signal (module doc)."""
    a = np.asarray(tsa, np.float64)
    keep = regular_mask(a.size, mesh_order, n_harmonics, sidebands)
    X = np.fft.rfft(a)
    return np.fft.irfft(np.where(keep, 0.0, X), n=a.size)


def envelope(x) -> np.ndarray:
    """|x + i H[x]| of a periodic record (one-sided FFT analytic signal; mean removed first)."""
    a = np.asarray(x, np.float64)
    a = a - a.mean()
    n = a.size
    X = np.fft.fft(a)
    w = np.zeros(n)
    w[0] = 1.0
    w[1:(n + 1) // 2] = 2.0
    if n % 2 == 0:
        w[n // 2] = 1.0
    return np.abs(np.fft.ifft(X * w))


def _kurt(a: np.ndarray) -> float:
    d = a - a.mean()
    m2 = float(np.mean(d * d))
    if m2 <= 0.0:
        return math.nan
    return float(np.mean(d**4) / m2**2)


def indicators_of_tsa(tsa, mesh_order: int, n_harmonics: Optional[int] = None, sidebands: int = 1) -> dict:
    """The indicators (`INDICATORS`) of a one-revolution TSA: floats (NaN where the
    difference signal is identically zero, e.g. a perfect mesh)."""
    a = np.asarray(tsa, np.float64)
    if a.ndim != 1 or a.size < 8 or not np.all(np.isfinite(a)):
        raise ValueError(f"tsa must be a finite 1-D array of at least 8 points, got shape {a.shape}")
    keep = regular_mask(a.size, mesh_order, n_harmonics, sidebands)
    d = difference_signal(a, mesh_order, n_harmonics, sidebands)
    amp = np.abs(np.fft.rfft(a)) * 2.0 / a.size
    h = np.flatnonzero(keep)
    h = h[(h > 0) & (h % mesh_order == 0)]
    if a.size % 2 == 0:
        amp[-1] /= 2.0
    msum = float(np.sum(amp[h]))
    env = envelope(d)
    zero = float(np.sqrt(np.mean(d * d))) <= 1e-12 * max(float(np.max(np.abs(a))), 1e-300)
    k = math.nan if zero else _kurt(d)
    return {"rms": float(np.sqrt(np.mean((d - d.mean()) ** 2))), "kurtosis": k,
            "fm0": float(np.ptp(a) / msum) if msum > 0 else math.nan, "fm4": k,
            "envelope_rms": float(np.sqrt(np.mean(env**2))), "envelope_kurtosis": math.nan if zero else _kurt(env)}


def condition_indicators(x, fs_hz, mesh_order: int, *, speed_rps=None, tach=None, pulses_per_rev: int = 1,
                         samples_per_rev: Optional[int] = None, shaft_ratio: float = 1.0,
                         n_harmonics: Optional[int] = None, sidebands: int = 1) -> dict:
    """TSA of x over the shaft's revolutions, then `indicators_of_tsa`. mesh_order: teeth
    of the monitored gear (on the shaft turning at shaft_ratio x the reference's speed);
    samples_per_rev default: the next power of two at or above both 8 x mesh_order and
    fs_hz / (the shaft's mean speed), so the angular rate is at least the time rate (no
    anti-alias low-pass: the TSA keeps the record's whole band), at least 256. Also
    returns samples_per_rev."""
    mo = _checks.integer("mesh_order", mesh_order, 1, 100_000)
    if samples_per_rev is None:
        fs_ = _checks.number("fs_hz", fs_hz, 0.0, None, lo_open=True, unit="Hz")
        ratio = _checks.number("shaft_ratio", shaft_ratio, 0.0, 1e4, lo_open=True)
        if speed_rps is not None:
            mean_speed = float(np.mean(np.asarray(speed_rps, np.float64))) * ratio
        elif tach is not None:
            edges = S.tach_edges(np.asarray(tach, np.float64), fs_)
            ppr = _checks.integer("pulses_per_rev", pulses_per_rev, 1, 100_000)
            mean_speed = ((edges.size - 1) / ppr / (edges[-1] - edges[0]) if edges.size > 1 else 1.0) * ratio
        else:
            mean_speed = 0.0
        need = max(8 * mo, fs_ / mean_speed if mean_speed > 0 else 0.0, 256)
        samples_per_rev = 1 << int(math.ceil(math.log2(need) - 1e-12))
    tsa = time_synchronous_average(x, fs_hz, speed_rps=speed_rps, tach=tach, pulses_per_rev=pulses_per_rev,
                                   samples_per_rev=samples_per_rev, shaft_ratio=shaft_ratio)
    out = indicators_of_tsa(tsa, mo, n_harmonics, sidebands)
    out["samples_per_rev"] = int(samples_per_rev)
    return out


# ---------------------------------------------------------------------- jax
def resample_constant_speed_jnp(x, fs_hz: float, speed_rps: float, samples_per_rev: int, n_rev: Optional[int] = None):
    """x (..., T) at fs_hz [Hz] to uniform shaft angle at a constant speed [rps] (linear
    interpolation; differentiable in x): (..., n_rev x samples_per_rev), n_rev default all
    whole revolutions. No anti-alias filter: samples_per_rev x speed should be >= fs_hz, or x
    band-limited below samples_per_rev x speed / 2."""
    x = jnp.asarray(x)
    T = x.shape[-1]
    spr = _checks.integer("samples_per_rev", samples_per_rev, 8, 1_000_000)
    fs_hz = _checks.number("fs_hz", fs_hz, 0.0, None, lo_open=True, unit="Hz")
    sp = _checks.number("speed_rps", speed_rps, 0.0, None, lo_open=True, unit="rps")
    whole = int(math.floor((T - 1) / fs_hz * sp + 1e-9))
    n_rev = whole if n_rev is None else _checks.integer("n_rev", n_rev, 1, whole)
    if n_rev < 1:
        raise ValueError("the record covers less than one whole revolution")
    u = jnp.arange(n_rev * spr) / spr / sp * fs_hz        # fractional sample index of each angle
    i0 = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, T - 2)
    w = u - i0
    return x[..., i0] * (1.0 - w) + x[..., i0 + 1] * w


def tsa_jnp(x_angle, samples_per_rev: int):
    """Mean over whole revolutions of an angle-domain signal (..., n_rev x spr) -> (..., spr)."""
    x = jnp.asarray(x_angle)
    n_rev = x.shape[-1] // samples_per_rev
    return jnp.mean(x[..., : n_rev * samples_per_rev].reshape(x.shape[:-1] + (n_rev, samples_per_rev)), -2)


def difference_signal_jnp(tsa, mesh_order: int, n_harmonics: Optional[int] = None, sidebands: int = 1):
    n = tsa.shape[-1]
    keep = jnp.asarray(regular_mask(n, mesh_order, n_harmonics, sidebands))
    return jnp.fft.irfft(jnp.where(keep, 0.0, jnp.fft.rfft(tsa, axis=-1)), n=n, axis=-1)


def kurtosis_jnp(x, axis: int = -1):
    d = x - jnp.mean(x, axis, keepdims=True)
    m2 = jnp.mean(d * d, axis)
    return jnp.mean(d**4, axis) / m2**2


def envelope_jnp(x):
    n = x.shape[-1]
    w = np.zeros(n)
    w[0] = 1.0
    w[1:(n + 1) // 2] = 2.0
    if n % 2 == 0:
        w[n // 2] = 1.0
    d = x - jnp.mean(x, -1, keepdims=True)
    return jnp.abs(jnp.fft.ifft(jnp.fft.fft(d, axis=-1) * w, axis=-1))


def fm0_jnp(tsa, mesh_order: int, n_harmonics: Optional[int] = None, sidebands: int = 1):
    n = tsa.shape[-1]
    keep = regular_mask(n, mesh_order, n_harmonics, sidebands)
    h = np.flatnonzero(keep)
    h = h[(h > 0) & (h % mesh_order == 0)]
    scale = np.where(h == n // 2, 1.0, 2.0) if n % 2 == 0 else np.full(h.size, 2.0)
    amp = jnp.abs(jnp.fft.rfft(tsa, axis=-1)[..., h]) * scale / n
    return (jnp.max(tsa, -1) - jnp.min(tsa, -1)) / jnp.sum(amp, -1)


def indicators_of_tsa_jnp(tsa, mesh_order: int, n_harmonics: Optional[int] = None, sidebands: int = 1) -> dict:
    """`indicators_of_tsa` in JAX (dict of arrays; differentiable in tsa where defined)."""
    tsa = jnp.asarray(tsa)
    d = difference_signal_jnp(tsa, mesh_order, n_harmonics, sidebands)
    env = envelope_jnp(d)
    k = kurtosis_jnp(d)
    return {"rms": jnp.sqrt(jnp.mean((d - jnp.mean(d, -1, keepdims=True)) ** 2, -1)), "kurtosis": k,
            "fm0": fm0_jnp(tsa, mesh_order, n_harmonics, sidebands), "fm4": k,
            "envelope_rms": jnp.sqrt(jnp.mean(env**2, -1)), "envelope_kurtosis": kurtosis_jnp(env)}
