"""Machine-independent features of a gear-pair vibration record, for fault classifiers.

`features(x, fs_hz, speed_rps, z_pinion, z_gear)` order-tracks the record to each wheel's
shaft angle and returns named features that do not depend on the machine's size, speed
or tooth counts (only ratios, normalised orders and dimensionless indicators):

- per wheel w (prefix "pinion_" / "gear_"), on the time-synchronous average (TSA) over
  w's shaft (`gearjax.diagnostics`: Stewart 1977; McFadden 1987; Zakrajsek et al. 1993):
  - fm0, fm4, envelope_kurtosis: the condition indicators of the TSA
    (`indicators_of_tsa_jnp`);
  - residual: RMS of the difference signal d / RMS of the TSA (what is not the regular
    meshing);
  - mesh_h1..mesh_h3: 0-peak amplitude of mesh harmonic h (order h z_w of w's shaft) /
    RMS of the TSA;
  - sideband_h1..sideband_h3: the sidebands' share S / sqrt(A_h^2 + S^2) in [0, 1), S the
    root-sum-square of the amplitudes of the sidebands h z_w +- 1..3 (shaft orders of w:
    modulation once per revolution of w, a local fault or an eccentricity) and A_h the
    harmonic's (bounded where a harmonic vanishes);
  - peak_tooth: the largest tooth-long window's mean power of d / d's mean power (a
    local fault concentrates d on one tooth's passage: 1 for stationary d, up to z_w);
- record (prefix "record_"): kurtosis and crest factor of the whole record (mean
  removed, band-limited);
- spectrum_b00..: the record's order spectrum (pinion-shaft angle, whole record) in
  bins of `bin_width` mesh orders from 0 to `max_mesh_order`: each bin's share of the
  spectrum's power, as log10 (share + 1e-8) (-80 dB: a measured record's dynamic range).

Every feature is computed from the record low-passed to `band_mesh_orders` mesh orders,
order-tracked at a number of samples per revolution set by the tooth count alone: the
same vibration sampled at 20 kHz or at 258.4 kHz gives the same features.
Differentiable in x (JAX) for a constant speed (a float `speed_rps`); a speed per sample
or a tach uses `gearjax.signals.angular_resample` (NumPy, cubic) for the order tracking.

Memory: a NumPy record stays in NumPy wherever an array's shape depends on the record's
length or speed (the filter, the order tracking, the TSA, the record's moments, the
spectrum); only the per-wheel arrays of spr samples (fixed by the tooth count) go through
JAX. Eager JAX compiles a program per new shape and keeps it: a training set of records
of every length (random speeds) grew to 10.7 GB and failed ("Cannot allocate memory")
before this.
"""
from __future__ import annotations

import functools
import math
from typing import Optional

import jax.numpy as jnp
import numpy as np

from . import _checks
from . import signals as S
from .diagnostics import difference_signal_jnp, envelope_jnp, fm0_jnp, kurtosis_jnp, tsa_jnp

__all__ = ["features", "feature_names", "feature_vector"]

_WHEEL = ("fm0", "fm4", "envelope_kurtosis", "residual", "mesh_h1", "mesh_h2", "mesh_h3",
          "sideband_h1", "sideband_h2", "sideband_h3", "peak_tooth")
_SIDEBANDS = 3


def feature_names(bin_width: float = 0.1, max_mesh_order: float = 3.5) -> tuple:
    """The names `features` returns, in the order of `feature_vector`."""
    n_bins = _n_bins(bin_width, max_mesh_order)
    return (tuple(f"{w}_{k}" for w in ("pinion", "gear") for k in _WHEEL) + ("record_kurtosis", "record_crest")
            + tuple(f"spectrum_b{i:02d}" for i in range(n_bins)))


def _n_bins(bin_width, max_mesh_order) -> int:
    bw = _checks.number("bin_width", bin_width, 0.0, 1.0, lo_open=True, unit="mesh orders")
    mx = _checks.number("max_mesh_order", max_mesh_order, 0.5, 20.0, unit="mesh orders")
    return int(round(mx / bw))


def _spr(z: int, band: float) -> int:
    """Samples per revolution of a shaft of z teeth: a power of two >= 2.5 (band + 1) z
    (the low-pass's stop order below the Nyquist order with a margin), at least 256; not a function
    of fs, so a record gives the same features at any sampling rate."""
    need = max(2.5 * (band + 1.0) * z, 256)
    return 1 << int(math.ceil(math.log2(need) - 1e-12))


def _lowpass(x, fs: float, f_cut: float, f_stop: float, up: int):
    """x (..., T) low-passed, zero phase and linear in x: its DFT lines kept up to f_cut
    [Hz], removed above f_stop, a raised cosine between; returned `up` times oversampled
    ((..., up T) at up fs: the band-limited interpolant, exact), so that the order
    tracking's cubic interpolation sees at least 256 samples per period of f_stop."""
    T = x.shape[-1]
    f = np.fft.rfftfreq(T, 1.0 / fs)
    keep = np.where(f <= f_cut, 1.0, np.where(f >= f_stop, 0.0,
                                               0.5 * (1 + np.cos(np.pi * (f - f_cut) / (f_stop - f_cut)))))
    if T % 2 == 0 and up > 1:
        keep[-1] *= 0.5                 # the Nyquist line of an even record splits between +-fs/2
    if isinstance(x, np.ndarray):
        return np.fft.irfft(np.fft.rfft(x, axis=-1) * keep, n=up * T, axis=-1) * up
    return jnp.fft.irfft(jnp.fft.rfft(x, axis=-1) * keep, n=up * T, axis=-1) * up


def _resample(x, fs: float, shaft_rps: float, spr: int, t0: float, t1: float):
    """x (..., T) at fs [Hz] at uniform angles of a shaft at a constant speed [rps], from
    time t0 [s] on: (..., n_rev spr), n_rev the whole revolutions before t1 [s] (inside the
    record). Keys' cubic convolution (a = -1/2;
    Keys 1981, IEEE Trans. ASSP 29:1153), interpolation error O((f / fs)^4) for a line at
    f, where the linear one's O((f / fs)^2) aliases into the angle domain; linear in x."""
    T = x.shape[-1]
    n_rev = int(math.floor((t1 - t0) * shaft_rps + 1e-9))
    u = (t0 + np.arange(n_rev * spr) / spr / shaft_rps) * fs      # fractional sample index
    i = np.floor(u).astype(np.int64)
    t = u - i

    def k(d):           # Keys' kernel at distance d
        d = np.abs(d)
        return np.where(d <= 1, 1.5 * d**3 - 2.5 * d**2 + 1, np.where(d < 2, -0.5 * d**3 + 2.5 * d**2 - 4 * d + 2, 0.0))
    idx = np.clip(np.stack([i - 1, i, i + 1, i + 2]), 0, T - 1)   # the first interval: its left neighbour repeated
    w = np.stack([k(t + 1), k(t), k(1 - t), k(2 - t)])
    xs = x[..., idx]                                              # (..., 4, n)
    return jnp.sum(xs * w, -2) if not isinstance(x, np.ndarray) else np.sum(xs * w, -2)


@functools.lru_cache(maxsize=64)
def _floor_sequence(spr: int, z: int) -> np.ndarray:
    """The fixed white sequence of the difference-signal floor: spr standard normal values
    (NumPy's PCG64, seed 0), the mesh harmonics and first sidebands removed as from d
    (`difference_signal_jnp`), scaled to unit RMS. Deterministic: the same floor for
    every record and machine of these spr and z."""
    g = np.random.default_rng(0).standard_normal(spr)
    g = np.asarray(difference_signal_jnp(jnp.asarray(g - g.mean()), z, None, 1))
    g = g / np.sqrt(np.mean(g**2))
    g.setflags(write=False)             # cached: shared by every call
    return g


def _tsa(xa, spr: int):
    """`tsa_jnp` of xa (..., n_rev spr); NumPy in, NumPy out (module doc, "Memory")."""
    if not isinstance(xa, np.ndarray):
        return tsa_jnp(xa, spr)
    n_rev = xa.shape[-1] // spr
    return xa[..., : n_rev * spr].reshape(xa.shape[:-1] + (n_rev, spr)).mean(-2)


def _wheel(xa, spr: int, z: int, floor: float = 0.0) -> dict:
    """The per-wheel features of the angle-domain record xa (..., n_rev spr) of that wheel;
    floor > 0: the difference signal d plus `floor` x the TSA's RMS of a fixed white
    sequence (`_floor_sequence`) before fm4, envelope kurtosis, residual and peak_tooth."""
    tsa = _tsa(xa, spr)
    tsa = tsa - jnp.mean(tsa, -1, keepdims=True)
    rms_t = jnp.sqrt(jnp.mean(tsa**2, -1))
    d = difference_signal_jnp(tsa, z, None, 1)
    if floor > 0.0:
        d = d + floor * rms_t[..., None] * _floor_sequence(spr, z)
    amp = jnp.abs(jnp.fft.rfft(tsa, axis=-1)) * 2.0 / spr
    # fm4 and the envelope kurtosis as `indicators_of_tsa_jnp` defines them, on d (floored)
    out = {"fm0": fm0_jnp(tsa, z, None, 1), "fm4": kurtosis_jnp(d), "envelope_kurtosis": kurtosis_jnp(envelope_jnp(d)),
           "residual": jnp.sqrt(jnp.mean(d**2, -1)) / rms_t}
    for h in (1, 2, 3):
        a_h = amp[..., h * z]
        sb = np.r_[h * z - np.arange(1, _SIDEBANDS + 1), h * z + np.arange(1, _SIDEBANDS + 1)]
        out[f"mesh_h{h}"] = a_h / rms_t
        s_h = jnp.sqrt(jnp.sum(amp[..., sb] ** 2, -1))
        out[f"sideband_h{h}"] = s_h / jnp.sqrt(a_h**2 + s_h**2 + 1e-30)
    # one tooth's passage: spr / z samples; its window's mean power by a circular box filter
    w = max(1, int(round(spr / z)))
    box = np.zeros(spr)
    box[:w] = 1.0 / w
    p = d**2
    local = jnp.fft.irfft(jnp.fft.rfft(p, axis=-1) * np.fft.rfft(box), n=spr, axis=-1)
    out["peak_tooth"] = jnp.max(local, -1) / jnp.mean(p, -1)
    return out


def features(x, fs_hz, speed_rps=None, z_pinion=None, z_gear=None, *, tach=None, pulses_per_rev: int = 1,
             band_mesh_orders: float = 5.5, bin_width: float = 0.1, max_mesh_order: float = 3.5,
             floor: float = 0.0) -> dict:
    """Features (module doc) of the record x ((T,) or (k, T): k records of one machine) at
    fs_hz [Hz]; speed_rps: the pinion (input) shaft's speed [rps], a float (constant,
    differentiable path) or one value per sample; or tach: its pulse train ((T,),
    `pulses_per_rev` rising edges per pinion revolution). z_pinion, z_gear: tooth counts.
    Returns {name: array (k,) or scalar} in the order of `feature_names`; the record must
    cover at least 2 revolutions of the gear. band_mesh_orders: the record is low-passed
    to that many mesh orders first (at the mean mesh frequency; fs_hz must exceed twice
    it, plus one mesh order of raised-cosine edge), so the features of one machine's
    vibration are the same at any sampling rate. floor: the difference signal's noise
    floor, a share of the TSA's RMS (0: none; `_wheel`): a noise-free record, whose d
    may vanish (identical teeth), then gives the indicators of one measured with a
    sensor floor at that level, not ratios of round-off."""
    zp = _checks.integer("z_pinion", z_pinion, 5, 1000)
    zg = _checks.integer("z_gear", z_gear, 5, 1000)
    fs = _checks.number("fs_hz", fs_hz, 0.0, None, lo_open=True, unit="Hz")
    n_bins = _n_bins(bin_width, max_mesh_order)
    floor = _checks.number("floor", floor, 0.0, 1.0, note="a share of the TSA's RMS")
    band = _checks.number("band_mesh_orders", band_mesh_orders, max_mesh_order, 20.0, unit="mesh orders",
                          note="at least max_mesh_order")
    xa = jnp.asarray(x, jnp.float64) if not isinstance(x, np.ndarray) else np.asarray(x, np.float64)
    if xa.ndim not in (1, 2) or xa.shape[-1] < 16:
        raise ValueError(f"x must have shape (T,) or (k, T) with T >= 16, got {tuple(xa.shape)}")
    T = xa.shape[-1]
    if (speed_rps is None) == (tach is None):
        raise ValueError("give one of speed_rps (the pinion shaft's speed, rps) or tach")
    constant = tach is None and np.ndim(speed_rps) == 0
    if constant:
        sp = _checks.number("speed_rps", speed_rps, 0.0, 1e4, lo_open=True, unit="rps")
        mean_sp = sp
    elif tach is None:
        prof = np.asarray(speed_rps, np.float64)
        if prof.shape != (T,) or not np.all(np.isfinite(prof)) or np.any(prof <= 0):
            raise ValueError(f"speed_rps must be a positive float or {T} positive finite values (one per sample)")
        mean_sp = float(prof.mean())
    else:
        edges = S.tach_edges(np.asarray(tach, np.float64), fs)
        ppr = _checks.integer("pulses_per_rev", pulses_per_rev, 1, 100_000)
        if edges.size < 2:
            raise ValueError(f"tach has {edges.size} rising edges; need at least 2")
        t = np.arange(T) / fs
        ang = np.interp(t, edges, np.arange(edges.size) / ppr, left=np.nan, right=np.nan)
        prof = np.gradient(ang, t)
        ok = np.isfinite(prof)
        prof = np.where(ok, prof, np.nanmean(prof))
        mean_sp = float(prof.mean())
    gear_revs = (T - 1) / fs * mean_sp * zp / zg
    if gear_revs < 2.0:
        raise ValueError(f"x covers {gear_revs:.3g} revolutions of the gear; features need at least 2")
    f_cut, f_stop = band * zp * mean_sp, (band + 1.0) * zp * mean_sp
    if fs <= 2.0 * f_stop:
        raise ValueError(f"fs_hz = {fs:g} must exceed twice the band's edge ({band:g} + 1 mesh orders at "
                         f"{zp * mean_sp:g} Hz mesh frequency: {f_stop:g} Hz)")
    # tapered to zero over the first and last 2 mesh periods (a raised cosine), so that the
    # DFT's periodic extension of the record is smooth and the filter's ringing stays near
    # the ends, which are dropped below
    t = np.arange(T) / fs
    t_taper = 2.0 / (f_stop - f_cut)
    edge = np.minimum(t, t[-1] - t) / t_taper
    taper = np.where(edge >= 1.0, 1.0, 0.5 * (1 - np.cos(np.pi * np.clip(edge, 0.0, 1.0))))
    up = max(1, int(math.ceil(256.0 * f_stop / fs)))
    xa = _lowpass(xa * taper, fs, f_cut, f_stop, up)
    fs, T = fs * up, T * up
    if not constant:
        prof = np.repeat(prof, up)
    # the ends ring (the DFT filters the record as if it were periodic): the order tracking
    # starts t_edge = 4 / (f_stop - f_cut) (4 mesh periods) after the first sample and
    # ends as long before the last, where the edge's ringing has decayed (a time, not a
    # sample count: the same stretch of the vibration at every sampling rate)
    t_edge = 4.0 / (f_stop - f_cut)
    t_end = (T - 1) / fs - t_edge
    if (t_end - t_edge) * mean_sp * zp / zg < 2.0:
        raise ValueError(f"x covers too few revolutions of the gear: features need at least 2 after dropping "
                         f"{t_edge * 1e3:.3g} ms (4 mesh periods) at each end")
    i0, i1 = int(math.ceil(t_edge * fs)), int(math.floor(t_end * fs)) + 1
    if not constant:
        xa, prof = xa[..., i0:i1], prof[i0:i1]

    def angle(ratio, spr):
        if constant:
            return _resample(xa, fs, sp * ratio, spr, t_edge, t_end)
        rows = np.atleast_2d(np.asarray(xa))
        r = [S.angular_resample(row, fs, speed_rps=prof * ratio, samples_per_rev=spr, antialias=False).x
             for row in rows]
        n = min(len(a) for a in r)
        out = np.stack([a[:n] for a in r])
        out = out if np.ndim(xa) == 2 else out[0]
        return out if isinstance(xa, np.ndarray) else jnp.asarray(out)

    out, tracked = {}, {}
    for name, z, ratio in (("pinion", zp, 1.0), ("gear", zg, zp / zg)):
        spr = _spr(z, band)
        tracked[name] = angle(ratio, spr)
        for k, v in _wheel(tracked[name], spr, z, floor).items():
            out[f"{name}_{k}"] = v
    if constant:
        xa = xa[..., i0:i1]
    # shapes set by the record's length: NumPy for a NumPy record (module doc, "Memory")
    xp = np if isinstance(xa, np.ndarray) else jnp
    r = xa - xp.mean(xa, -1, keepdims=True)          # the band-limited record, its ends dropped
    m2 = xp.mean(r**2, -1)
    out["record_kurtosis"] = xp.mean(r**4, -1) / m2**2
    out["record_crest"] = xp.max(xp.abs(r), -1) / xp.sqrt(m2)
    # the order spectrum of the pinion-angle record (tracked above), in mesh-order bins
    spr = _spr(zp, band)
    tp = tracked["pinion"]
    xq = np if isinstance(tp, np.ndarray) else jnp
    a = tp - xq.mean(tp, -1, keepdims=True)
    power = xq.abs(xq.fft.rfft(a, axis=-1)) ** 2
    mesh_orders = np.fft.rfftfreq(a.shape[-1], 1.0 / spr) / zp
    total = xq.sum(power[..., 1:], -1)
    b = np.floor(mesh_orders / (max_mesh_order / n_bins)).astype(int)
    for i in range(n_bins):
        sel = np.flatnonzero((b == i) & (np.arange(b.size) > 0))
        out[f"spectrum_b{i:02d}"] = jnp.asarray(xq.log10(xq.sum(power[..., sel], -1) / total + 1e-8))
    out["record_kurtosis"], out["record_crest"] = jnp.asarray(out["record_kurtosis"]), jnp.asarray(out["record_crest"])
    return out


def feature_vector(feats: dict, bin_width: float = 0.1, max_mesh_order: float = 3.5):
    """The features as one array (..., n_features), in the order of `feature_names`."""
    return jnp.stack([jnp.asarray(feats[k]) for k in feature_names(bin_width, max_mesh_order)], -1)
