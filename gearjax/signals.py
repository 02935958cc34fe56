"""Gear-vibration signal processing: RMS, PSD, angular resampling, order spectra,
time-synchronous averaging (TSA) and gear condition indicators.

Host-side functions take and return float64 NumPy arrays (SI units: seconds, Hz,
and the signal's own unit, e.g. g or m/s^2).  Angles are in shaft *revolutions*;
an "order" is a frequency in cycles per revolution of the reference shaft.
``rms_jnp`` and ``order_amplitudes_jnp`` are JAX versions for differentiable losses.

References
----------
* Stewart, R. M. (1977). Some useful data analysis techniques for gearbox
  diagnostics. Report MHM/R/10/77, Machine Health Monitoring Group, ISVR,
  University of Southampton.  (TSA residual / difference signals, FM0, FM4.)
* McFadden, P. D. (1987). Examination of a technique for the early detection of
  failure in gears by signal processing of the time domain average of the
  meshing vibration. Mech. Syst. Signal Process. 1(2), 173-183.
* McFadden, P. D. (1989). Interpolation techniques for time domain averaging of
  gear vibration. Mech. Syst. Signal Process. 3(1), 87-97.  (Angular resampling.)
* Randall, R. B. (2011). Vibration-based Condition Monitoring. Wiley, ch. 3, 5.
* Zakrajsek, J. J., Townsend, D. P., Decker, H. J. (1993). An analysis of gear
  fault detection methods as applied to pitting fatigue failure data.
  NASA TM-105950.  (FM0/FM4 definitions as used here.)
"""
from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from scipy import interpolate, signal

from . import _checks
from ._interp import rfft_power_weights

__all__ = [
    "rms", "rms_jnp", "welch_psd", "decimate", "tach_edges", "AngularSignal",
    "angular_resample", "order_spectrum", "averaged_order_spectrum", "order_amplitudes_jnp",
    "mesh_harmonic_amplitudes", "tsa", "regular_signal", "difference_signal",
    "kurtosis", "crest_factor", "fm0", "fm4",
]


# --------------------------------------------------------------------------- checks
def _as_1d(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {a.shape}")
    if a.size < 2:
        raise ValueError(f"{name} must have at least 2 samples, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    return a


def _positive(v, name: str) -> float:
    return _checks.number(name, v, 0.0, None, lo_open=True)


def _positive_int(v, name: str, minimum: int = 1) -> int:
    if isinstance(v, float):
        raise ValueError(f"{name} must be an integer, got {v!r}")
    return _checks.integer(name, v, minimum, None)


def _check_band(band, fs: float) -> tuple[float, float]:
    try:
        lo, hi = (float(b) for b in band)
    except (TypeError, ValueError):
        raise ValueError(f"band must be a (low_hz, high_hz) pair, got {band!r}") from None
    if not (0.0 <= lo < hi <= fs / 2):
        raise ValueError(f"band must satisfy 0 <= low < high <= fs_hz/2 = {fs / 2:g} Hz, got {band!r}")
    return lo, hi


# --------------------------------------------------------------------------- RMS / PSD
def rms(x, fs_hz=None, band=None, *, method: str = "fft", filter_order: int = 4,
        remove_mean: bool = True) -> float:
    """Root-mean-square value of ``x`` (same unit as ``x``).

    ``remove_mean`` (default) subtracts the mean first, i.e. the AC RMS = standard
    deviation; accelerometer records usually carry an electrical DC offset.
    With ``band=(low_hz, high_hz)`` (needs ``fs_hz`` in Hz) the RMS is band-limited:
    ``method="fft"`` sums single-sided power of the rFFT bins with
    low <= f <= high (Parseval; exact for the record), ``method="butter"`` applies a
    zero-phase Butterworth band-pass (``scipy.signal.sosfiltfilt``, order
    ``filter_order``; low-pass if low == 0, high-pass if high == fs_hz/2).
    """
    a = _as_1d(x, "x")
    if remove_mean:
        a = a - a.mean()
    if band is None:
        return float(np.sqrt(np.mean(a * a)))
    if fs_hz is None:
        raise ValueError("fs_hz is required when band is given")
    fs_hz = _positive(fs_hz, "fs_hz")
    lo, hi = _check_band(band, fs_hz)
    if method == "fft":
        return _band_rms_fft(a, fs_hz, lo, hi)
    if method == "butter":
        return _band_rms_butter(a, fs_hz, lo, hi, _positive_int(filter_order, "filter_order"))
    raise ValueError(f"method must be 'fft' or 'butter', got {method!r}")


def _band_rms_fft(a: np.ndarray, fs: float, lo: float, hi: float) -> float:
    n = a.size
    w = rfft_power_weights(n, fs, (lo, hi))
    return float(np.sqrt(np.sum(w * np.abs(np.fft.rfft(a)) ** 2)) / n)


def _band_rms_butter(a: np.ndarray, fs: float, lo: float, hi: float, order: int) -> float:
    nyq = fs / 2
    if lo <= 0 and hi >= nyq:
        y = a
    elif lo <= 0:
        y = signal.sosfiltfilt(signal.butter(order, hi, "lowpass", fs=fs, output="sos"), a)
    elif hi >= nyq:
        y = signal.sosfiltfilt(signal.butter(order, lo, "highpass", fs=fs, output="sos"), a)
    else:
        y = signal.sosfiltfilt(signal.butter(order, [lo, hi], "bandpass", fs=fs, output="sos"), a)
    return float(np.sqrt(np.mean(y * y)))


def rms_jnp(x, fs_hz=None, band=None, *, axis: int = -1, remove_mean: bool = True):
    """JAX RMS along ``axis`` (differentiable); optional FFT-mask band ``(lo, hi)`` Hz.

    Same definition as :func:`rms` with ``method="fft"``; ``band`` and ``fs_hz`` must be
    static Python numbers.
    """
    x = jnp.asarray(x)
    if remove_mean:
        x = x - jnp.mean(x, axis=axis, keepdims=True)
    if band is None:
        return jnp.sqrt(jnp.mean(x * x, axis=axis))
    if fs_hz is None:
        raise ValueError("fs_hz is required when band is given")
    fs_hz = _positive(fs_hz, "fs_hz")
    lo, hi = _check_band(band, fs_hz)
    n = x.shape[axis]
    w = rfft_power_weights(n, fs_hz, (lo, hi))
    P = jnp.abs(jnp.fft.rfft(x, axis=axis)) ** 2
    P = jnp.moveaxis(P, axis, -1)
    return jnp.sqrt(jnp.sum(P * w, axis=-1)) / n


def welch_psd(x, fs_hz, nperseg: int = 8192, *, window: str = "hann",
              noverlap=None, detrend: str = "constant"):
    """One-sided Welch power spectral density (``scipy.signal.welch``).

    Returns ``(f_hz, psd)``, psd in unit^2/Hz (e.g. g^2/Hz); ``nperseg`` is
    clipped to the record length.  Welch, P. D. (1967), IEEE Trans. Audio
    Electroacoust. 15(2), 70-73.
    """
    a = _as_1d(x, "x")
    fs_hz = _positive(fs_hz, "fs_hz")
    nperseg = min(_positive_int(nperseg, "nperseg", 2), a.size)
    f, p = signal.welch(a, fs=fs_hz, window=window, nperseg=nperseg,
                        noverlap=noverlap, detrend=detrend, scaling="density")
    return f, p


def decimate(x, q: int, *, axis: int = -1) -> np.ndarray:
    """Anti-aliased downsampling by the integer factor ``q`` along ``axis``.

    A simulated acceleration is the instantaneous value at each sample, not the output
    of an anti-aliasing filter as in a data-acquisition system: its content above the
    Nyquist frequency (mesh harmonics driven through the high modes) folds into the
    band (PHM09 train at 30 rps and fs 20 kHz: the mesh harmonics 480 k Hz fold onto
    the 160 Hz grid, gcd(480, 20000): a line there 200x the anti-aliased one;
    docs/calibration.md, "PHM09 spectrum: orders"). Simulate at q x fs and decimate:
    ``scipy.signal.resample_poly(x, 1, q)`` (polyphase FIR, Kaiser window beta 5,
    20 q + 1 taps, cut-off at the new Nyquist frequency, delay compensated; the ends
    are padded by linear extrapolation; the first and last ~40 output samples, four
    filter half-lengths, carry the filter's edge effect: discard them). Content within ~10 % below the new Nyquist frequency is
    partly attenuated; use the band well below it. Zero-phase, for analysis; the model of
    an acquisition front end (causal Butterworth, then decimation) is
    `gearjax.chain.MeasurementChain(decimate=q)`. Oppenheim & Schafer, Discrete-Time
    Signal Processing (3rd ed., 2010), s. 4.6.
    """
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0 or a.size == 0:
        raise ValueError("x must be a non-empty array")
    q = _positive_int(q, "q")
    if q == 1:
        return a.copy()
    if a.shape[axis] < 2 * q:
        raise ValueError(f"x has {a.shape[axis]} samples along axis {axis}, fewer than 2 q = {2 * q}")
    if not np.all(np.isfinite(a)):
        raise ValueError("x must be finite")
    return signal.resample_poly(a, 1, q, axis=axis, padtype="line")


# --------------------------------------------------------------------------- angular resampling
def tach_edges(tach, fs_hz, threshold=None, hysteresis: float = 0.1) -> np.ndarray:
    """Rising-edge times (s) of a tachometer pulse train, sub-sample accurate.

    The threshold defaults to mid-level ``(min + max)/2``; an edge is counted when
    the signal crosses it upwards after having been below
    ``threshold - hysteresis*(max - min)`` (Schmitt trigger against noise).  The
    crossing time is found by linear interpolation between the two samples that
    straddle the threshold.
    """
    v = _as_1d(tach, "tach")
    fs_hz = _positive(fs_hz, "fs_hz")
    if not 0.0 <= float(hysteresis) < 0.5:
        raise ValueError(f"hysteresis must be in [0, 0.5), got {hysteresis!r}")
    vmin, vmax = float(v.min()), float(v.max())
    if vmax - vmin <= 0:
        return np.empty(0)
    thr = 0.5 * (vmin + vmax) if threshold is None else float(threshold)
    low = thr - float(hysteresis) * (vmax - vmin)
    # Schmitt-trigger state: 1 at/above thr, 0 below low, otherwise hold (forward fill)
    defined = (v >= thr) | (v < low)
    idx = np.maximum.accumulate(np.where(defined, np.arange(v.size), 0))
    state = np.where(defined[idx], v[idx] >= thr, False)
    up = np.flatnonzero(~state[:-1] & state[1:])          # v[up] < thr <= v[up+1]
    frac = (thr - v[up]) / (v[up + 1] - v[up])
    return (up + frac) / fs_hz


class AngularSignal(NamedTuple):
    """Result of :func:`angular_resample`."""

    x: np.ndarray            # signal at uniform shaft angle, n_rev*samples_per_rev samples
    angle_rev: np.ndarray    # shaft angle of each sample (rev), starting at 0
    time_s: np.ndarray       # time at which each angular sample was taken (s)
    samples_per_rev: int
    n_rev: int


def angular_resample(x, fs_hz, tach=None, speed_rps=None, *, pulses_per_rev: int = 10,
                     samples_per_rev: int = 1024, kind: str = "cubic",
                     antialias: bool = True, threshold=None) -> AngularSignal:
    """Resample ``x`` (sampled at ``fs_hz`` Hz) to uniform angle of the tach shaft.

    Give exactly one of ``tach`` (pulse-train voltage, same length as ``x``,
    ``pulses_per_rev`` rising edges per revolution) or ``speed_rps`` (constant or
    per-sample shaft speed in rev/s).  With a tach, pulse k is assigned angle
    k/pulses_per_rev rev and the time-angle map between pulses is a cubic spline
    through the edge times (McFadden 1989; Randall 2011 s. 3.6.2).  The record is
    cut to whole revolutions starting at the first pulse (t=0 for ``speed_rps``),
    and ``x`` is evaluated at uniform angles by ``kind`` ("cubic" spline or
    "linear") interpolation.  If the angular sample rate falls below ``fs_hz``, a
    zero-phase 8th-order Butterworth low-pass at 0.4 x (lowest angular sample
    rate) is applied first (anti-aliasing).
    """
    a = _as_1d(x, "x")
    fs_hz = _positive(fs_hz, "fs_hz")
    spr = _positive_int(samples_per_rev, "samples_per_rev", 4)
    if kind not in ("cubic", "linear"):
        raise ValueError(f"kind must be 'cubic' or 'linear', got {kind!r}")
    if (tach is None) == (speed_rps is None):
        raise ValueError("give exactly one of tach or speed_rps")
    if tach is not None:
        t_nodes, ang_nodes = _angle_nodes_from_tach(tach, a.size, fs_hz, pulses_per_rev, threshold)
        t_of_angle = interpolate.CubicSpline(ang_nodes, t_nodes)
    else:
        t_nodes, ang_nodes = _angle_nodes_from_speed(speed_rps, a.size, fs_hz)
        t_of_angle = lambda th: np.interp(th, ang_nodes, t_nodes)  # noqa: E731
    n_rev = int(np.floor(ang_nodes[-1] + 1e-9))
    if n_rev < 1:
        raise ValueError("record covers less than one whole revolution")
    theta = np.arange(n_rev * spr) / spr
    t_theta = t_of_angle(theta)
    min_speed = float(np.min(np.diff(ang_nodes) / np.diff(t_nodes)))
    if antialias and spr * min_speed < fs_hz:
        cut = 0.4 * spr * min_speed
        a = signal.sosfiltfilt(signal.butter(8, cut, "lowpass", fs=fs_hz, output="sos"), a)
    t = np.arange(a.size) / fs_hz
    if kind == "cubic":
        xs = interpolate.CubicSpline(t, a, extrapolate=False)(t_theta)
    else:
        xs = np.interp(t_theta, t, a, left=np.nan, right=np.nan)
    if not np.all(np.isfinite(xs)):
        raise ValueError("angular samples fall outside the record")
    return AngularSignal(xs, theta, t_theta, spr, n_rev)


def _angle_nodes_from_tach(tach, n: int, fs: float, ppr, threshold):
    """(edge times s, edge angles rev) from the tach pulse train."""
    v = _as_1d(tach, "tach")
    if v.size != n:
        raise ValueError(f"tach must have the same length as x ({n}), got {v.size}")
    ppr = _positive_int(ppr, "pulses_per_rev")
    te = tach_edges(v, fs, threshold)
    if te.size < ppr + 1:
        raise ValueError(f"tach has {te.size} rising edges; need at least "
                         f"pulses_per_rev+1 = {ppr + 1} for one revolution")
    return te, np.arange(te.size) / ppr


def _angle_nodes_from_speed(speed_rps, n: int, fs: float):
    """(sample times s, cumulative angle rev) by trapezoidal integration of speed."""
    sp = np.asarray(speed_rps, dtype=np.float64)
    if sp.ndim == 0:
        sp = np.full(n, float(sp))
    if sp.shape != (n,):
        raise ValueError(f"speed_rps must be a scalar or have length {n}, got shape {sp.shape}")
    if not np.all(np.isfinite(sp)) or np.any(sp <= 0):
        raise ValueError("speed_rps must be positive and finite")
    t = np.arange(n) / fs
    ang = np.concatenate(([0.0], np.cumsum(0.5 * (sp[1:] + sp[:-1]) / fs)))
    return t, ang


# --------------------------------------------------------------------------- order spectra
def order_spectrum(x_angle, samples_per_rev: int, normalise_to: str = "input", ratio=None,
                   *, window: str = "rect", remove_mean: bool = True):
    """Single-sided, amplitude-correct order spectrum of an angle-domain signal.

    ``x_angle`` is sampled at ``samples_per_rev`` per revolution of the reference
    (tach, "input") shaft and is cut to whole revolutions, so with the default
    rectangular window every integer order lies exactly on a bin (resolution
    1/n_rev orders) and a sine of amplitude A at order k gives peak A.
    ``window="hann"`` divides by the window mean (coherent gain) so peaks are
    amplitude-correct for components on a bin.  ``normalise_to="output"`` returns
    orders of another shaft: ``ratio`` = reference-shaft speed / that shaft's speed
    (5.0 for the PHM09 helical gearbox, 48/16 x 40/24), i.e. orders x ratio.
    Returns ``(orders, amplitudes)`` (amplitude in the signal's unit, 0-peak).
    Randall (2011) s. 3.6; Brandt, Noise and Vibration Analysis (2011) s. 9.3.
    """
    spr = _positive_int(samples_per_rev, "samples_per_rev", 2)
    a = _as_1d(x_angle, "x_angle")
    n_rev = a.size // spr
    if n_rev < 1:
        raise ValueError(f"x_angle has {a.size} samples, fewer than samples_per_rev={spr}")
    a = a[: n_rev * spr]
    if remove_mean:
        a = a - a.mean()
    scale = _order_scale(normalise_to, ratio)
    n = a.size
    if window == "rect":
        w = np.ones(n)
    elif window == "hann":
        w = signal.get_window("hann", n)
    else:
        raise ValueError(f"window must be 'rect' or 'hann', got {window!r}")
    amp = np.abs(np.fft.rfft(a * w)) / np.sum(w)
    amp[1:] *= 2.0
    if n % 2 == 0:
        amp[-1] /= 2.0
    orders = np.fft.rfftfreq(n, 1.0 / spr) * scale
    return orders, amp


def averaged_order_spectrum(x_angle, samples_per_rev: int, revs_per_segment: int):
    """(orders, amplitudes 0-peak) of an angle-domain signal averaged over segments of
    ``revs_per_segment`` whole revolutions: Welch's method in the angle domain
    (``scipy.signal.welch``: Hann, 50 % overlap, mean power of the mean-removed segments),
    so a long record shows its lines over a smooth floor instead of a wall of noise bins.
    A tone on an integer order keeps its amplitude (the convention of `order_spectrum`);
    the resolution is 1 / revs_per_segment orders. Welch (1967); Brandt (2011) s. 9.3."""
    spr = _positive_int(samples_per_rev, "samples_per_rev", 2)
    revs = _positive_int(revs_per_segment, "revs_per_segment", 1)
    a = _as_1d(x_angle, "x_angle")
    n = spr * revs
    if a.size < n:
        raise ValueError(f"x_angle holds {a.size / spr:.3g} revolutions, fewer than revs_per_segment = {revs}")
    orders, p = signal.welch(a, fs=spr, window="hann", nperseg=n, noverlap=n // 2, detrend="constant",
                             scaling="spectrum")
    amp = np.sqrt(p)                        # one-sided power per bin: interior bins hold 2 |X|^2 / S^2
    amp[1:-1 if n % 2 == 0 else None] *= np.sqrt(2.0)
    return orders, amp


def _order_scale(normalise_to: str, ratio) -> float:
    if normalise_to == "input":
        if ratio is not None:
            raise ValueError("ratio is only used with normalise_to='output'")
        return 1.0
    if normalise_to == "output":
        if ratio is None:
            raise ValueError("ratio (input speed / output speed) is required for normalise_to='output'")
        return _positive(ratio, "ratio")
    raise ValueError(f"normalise_to must be 'input' or 'output', got {normalise_to!r}")


def order_amplitudes_jnp(x_angle, samples_per_rev: int, orders):
    """JAX amplitudes (0-peak) at integer multiples of 1/n_rev ``orders`` (differentiable).

    ``x_angle`` must hold whole revolutions (length n_rev*samples_per_rev); uses the
    rectangular-window convention of :func:`order_spectrum`.
    """
    x = jnp.asarray(x_angle)
    n = x.shape[-1]
    spr = _positive_int(samples_per_rev, "samples_per_rev", 2)
    if n % spr:
        raise ValueError(f"x_angle length {n} is not a multiple of samples_per_rev={spr}")
    idx = np.rint(np.asarray(orders, dtype=np.float64) * (n // spr)).astype(int)
    if np.any(idx < 1) or np.any(idx >= (n + 1) // 2):
        raise ValueError("orders must lie strictly between 0 and the Nyquist order")
    X = jnp.fft.rfft(x - jnp.mean(x, axis=-1, keepdims=True), axis=-1)
    return 2.0 * jnp.abs(X[..., idx]) / n


def mesh_harmonic_amplitudes(orders, amps, mesh_order, n_harmonics: int, sidebands: int = 0,
                             sideband_spacing=1.0, *, search_width: float = 0.0):
    """Amplitudes at mesh harmonics h*mesh_order (h=1..n_harmonics) and sidebands.

    Sidebands are at h*mesh_order + j*sideband_spacing, j = -sidebands..sidebands
    (spacing in the same orders as ``orders``, e.g. 1.0 for input-shaft sidebands).
    Each amplitude is the maximum of ``amps`` within +-``search_width`` orders of the
    target (nearest bin when 0).  Returns ``(target_orders, amplitudes)``, both of
    shape (n_harmonics, 2*sidebands+1); column ``sidebands`` is the harmonic itself.
    """
    o = _as_1d(orders, "orders")
    A = _as_1d(amps, "amps")
    if o.shape != A.shape:
        raise ValueError("orders and amps must have the same shape")
    mesh_order = _positive(mesh_order, "mesh_order")
    nh = _positive_int(n_harmonics, "n_harmonics")
    if isinstance(sidebands, bool) or not isinstance(sidebands, (int, np.integer)) or sidebands < 0:
        raise ValueError(f"sidebands must be an integer >= 0, got {sidebands!r}")
    spacing = _positive(sideband_spacing, "sideband_spacing")
    if search_width < 0:
        raise ValueError("search_width must be >= 0")
    j = np.arange(-sidebands, sidebands + 1)
    targets = np.arange(1, nh + 1)[:, None] * mesh_order + j[None, :] * spacing
    if targets.max() > o[-1] or targets.min() < o[0]:
        raise ValueError("a mesh harmonic or sideband lies outside the order range")
    out = np.empty_like(targets)
    for idx, tgt in np.ndenumerate(targets):
        m = np.abs(o - tgt) <= search_width
        out[idx] = A[m].max() if m.any() else A[np.argmin(np.abs(o - tgt))]
    return targets, out


# --------------------------------------------------------------------------- TSA & residuals
def tsa(x_angle, samples_per_rev: int) -> np.ndarray:
    """Time-synchronous average over whole revolutions (one revolution returned).

    Averaging N revolutions keeps components at integer orders and reduces
    asynchronous noise RMS by 1/sqrt(N) (Stewart 1977; McFadden 1987).
    """
    spr = _positive_int(samples_per_rev, "samples_per_rev", 2)
    a = _as_1d(x_angle, "x_angle")
    n_rev = a.size // spr
    if n_rev < 1:
        raise ValueError(f"x_angle has {a.size} samples, fewer than samples_per_rev={spr}")
    return a[: n_rev * spr].reshape(n_rev, spr).mean(axis=0)


def _regular_mask(n: int, mesh_order, n_harmonics, sidebands, shaft_orders) -> np.ndarray:
    mo = _positive_int(mesh_order, "mesh_order")
    nh = _positive_int(n_harmonics, "n_harmonics")
    if isinstance(sidebands, bool) or not isinstance(sidebands, (int, np.integer)) or sidebands < 0:
        raise ValueError(f"sidebands must be an integer >= 0, got {sidebands!r}")
    if isinstance(shaft_orders, bool) or not isinstance(shaft_orders, (int, np.integer)) or shaft_orders < 0:
        raise ValueError(f"shaft_orders must be an integer >= 0, got {shaft_orders!r}")
    n_bins = n // 2 + 1
    if nh * mo + sidebands >= n_bins:
        raise ValueError("highest mesh harmonic (+sidebands) exceeds the Nyquist order of the TSA")
    keep = np.zeros(n_bins, bool)
    keep[0] = True                                   # mean
    keep[1: shaft_orders + 1] = True                 # low shaft orders (optional)
    for h in range(1, nh + 1):
        keep[h * mo - sidebands: h * mo + sidebands + 1] = True
    return keep


def regular_signal(tsa_signal, mesh_order: int, n_harmonics: int, sidebands: int = 0,
                   *, shaft_orders: int = 0) -> np.ndarray:
    """Regular meshing signal of a one-revolution TSA (Stewart 1977).

    Keeps, in the FFT of the TSA (bin index = shaft order), the mean, the mesh
    harmonics h*mesh_order (h = 1..n_harmonics) with their +-1..``sidebands``
    shaft-order sidebands, and optionally shaft orders 1..``shaft_orders``; all
    other orders are zeroed.  ``mesh_order`` = number of teeth on the shaft.
    """
    a = _as_1d(tsa_signal, "tsa_signal")
    keep = _regular_mask(a.size, mesh_order, n_harmonics, sidebands, shaft_orders)
    X = np.fft.rfft(a)
    return np.fft.irfft(np.where(keep, X, 0.0), n=a.size)


def difference_signal(tsa_signal, mesh_order: int, n_harmonics: int, sidebands: int = 1,
                      *, shaft_orders: int = 0) -> np.ndarray:
    """Difference signal = TSA - regular signal (McFadden/Stewart FM4 convention:
    mesh harmonics and their first-order sidebands removed, ``sidebands=1``)."""
    a = _as_1d(tsa_signal, "tsa_signal")
    return a - regular_signal(a, mesh_order, n_harmonics, sidebands, shaft_orders=shaft_orders)


# --------------------------------------------------------------------------- indicators
def kurtosis(x) -> float:
    """Normalised (Pearson, non-excess) kurtosis m4/m2^2; 3 for Gaussian, 1.5 for a sine."""
    a = _as_1d(x, "x")
    d = a - a.mean()
    m2 = np.mean(d * d)
    if m2 == 0:
        raise ValueError("x is constant; kurtosis undefined")
    return float(np.mean(d ** 4) / m2 ** 2)


def crest_factor(x) -> float:
    """Crest factor = max|x - mean| / RMS(x - mean); sqrt(2) for a sine."""
    a = _as_1d(x, "x")
    d = a - a.mean()
    r = np.sqrt(np.mean(d * d))
    if r == 0:
        raise ValueError("x is constant; crest factor undefined")
    return float(np.max(np.abs(d)) / r)


def fm0(tsa_signal, mesh_amplitudes=None, *, mesh_order=None, n_harmonics=None) -> float:
    """FM0 = peak-to-peak(TSA) / sum of mesh-harmonic amplitudes (Stewart 1977).

    Give the amplitudes (0-peak, signal units) directly, or ``mesh_order`` and
    ``n_harmonics`` to take them from the TSA's own order spectrum.
    """
    a = _as_1d(tsa_signal, "tsa_signal")
    if mesh_amplitudes is None:
        if mesh_order is None or n_harmonics is None:
            raise ValueError("give mesh_amplitudes, or mesh_order and n_harmonics")
        mo = _positive_int(mesh_order, "mesh_order")
        nh = _positive_int(n_harmonics, "n_harmonics")
        if nh * mo >= (a.size + 1) // 2:
            raise ValueError("highest mesh harmonic exceeds the Nyquist order of the TSA")
        _, amp = order_spectrum(a, a.size)
        mesh_amplitudes = amp[mo * np.arange(1, nh + 1)]
    m = np.atleast_1d(np.asarray(mesh_amplitudes, dtype=np.float64))
    if m.size == 0 or not np.all(np.isfinite(m)) or m.sum() <= 0:
        raise ValueError("mesh_amplitudes must be finite with a positive sum")
    return float(np.ptp(a) / m.sum())


def fm4(difference) -> float:
    """FM4 = normalised kurtosis of the difference signal (Stewart 1977); ~3 for a
    healthy gear, rising with localised tooth damage."""
    try:
        return kurtosis(difference)
    except ValueError as e:
        raise ValueError(str(e).replace("x ", "difference ", 1)) from None
