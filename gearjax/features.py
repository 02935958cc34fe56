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
  removed);
- spectrum_b00..: the record's order spectrum (pinion-shaft angle, whole record) in
  bins of `bin_width` mesh orders from 0 to `max_mesh_order`: each bin's share of the
  spectrum's power, as log10 (share + 1e-12).

Differentiable in x (JAX) for a constant speed (a float `speed_rps`); a speed per sample
or a tach uses `gearjax.signals.angular_resample` (NumPy, cubic) for the order tracking.
"""
from __future__ import annotations

import math
from typing import Optional

import jax.numpy as jnp
import numpy as np

from . import _checks
from . import signals as S
from .diagnostics import indicators_of_tsa_jnp, kurtosis_jnp, regular_mask, resample_constant_speed_jnp, tsa_jnp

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


def _spr(z: int, fs: float, shaft_rps: float) -> int:
    """Samples per revolution of a shaft: a power of two >= 8 z (mesh harmonics and their
    sidebands below the Nyquist order) and >= fs / speed (the record's whole band)."""
    need = max(8 * z, fs / shaft_rps, 256)
    return 1 << int(math.ceil(math.log2(need) - 1e-12))


def _wheel(xa, spr: int, z: int) -> dict:
    """The per-wheel features of the angle-domain record xa (..., n_rev spr) of that wheel."""
    tsa = tsa_jnp(xa, spr)
    tsa = tsa - jnp.mean(tsa, -1, keepdims=True)
    ind = indicators_of_tsa_jnp(tsa, z, None, 1)
    rms_t = jnp.sqrt(jnp.mean(tsa**2, -1))
    keep = regular_mask(spr, z, None, 1)
    X = jnp.fft.rfft(tsa, axis=-1)
    d = jnp.fft.irfft(jnp.where(keep, 0.0, X), n=spr, axis=-1)
    amp = jnp.abs(X) * 2.0 / spr
    out = {"fm0": ind["fm0"], "fm4": ind["fm4"], "envelope_kurtosis": ind["envelope_kurtosis"],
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
             bin_width: float = 0.1, max_mesh_order: float = 3.5) -> dict:
    """Features (module doc) of the record x ((T,) or (k, T): k records of one machine) at
    fs_hz [Hz]; speed_rps: the pinion (input) shaft's speed [rps], a float (constant,
    differentiable path) or one value per sample; or tach: its pulse train ((T,),
    `pulses_per_rev` rising edges per pinion revolution). z_pinion, z_gear: tooth counts.
    Returns {name: array (k,) or scalar} in the order of `feature_names`; the record must
    cover at least 2 revolutions of the gear."""
    zp = _checks.integer("z_pinion", z_pinion, 5, 1000)
    zg = _checks.integer("z_gear", z_gear, 5, 1000)
    fs = _checks.number("fs_hz", fs_hz, 0.0, None, lo_open=True, unit="Hz")
    n_bins = _n_bins(bin_width, max_mesh_order)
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

    def angle(ratio, spr):
        if constant:
            return resample_constant_speed_jnp(xa, fs, sp * ratio, spr)
        rows = np.atleast_2d(np.asarray(xa))
        r = [S.angular_resample(row, fs, speed_hz=prof * ratio, samples_per_rev=spr).x for row in rows]
        n = min(len(a) for a in r)
        out = np.stack([a[:n] for a in r])
        return jnp.asarray(out if np.ndim(xa) == 2 else out[0])

    out = {}
    for name, z, ratio in (("pinion", zp, 1.0), ("gear", zg, zp / zg)):
        spr = _spr(z, fs, mean_sp * ratio)
        for k, v in _wheel(angle(ratio, spr), spr, z).items():
            out[f"{name}_{k}"] = v
    r = xa - jnp.mean(xa, -1, keepdims=True)
    out["record_kurtosis"] = kurtosis_jnp(r)
    out["record_crest"] = jnp.max(jnp.abs(r), -1) / jnp.sqrt(jnp.mean(r**2, -1))
    # the order spectrum of the pinion-angle record, in mesh-order bins
    spr = _spr(zp, fs, mean_sp)
    a = angle(1.0, spr)
    a = a - jnp.mean(a, -1, keepdims=True)
    power = jnp.abs(jnp.fft.rfft(a, axis=-1)) ** 2
    mesh_orders = np.fft.rfftfreq(a.shape[-1], 1.0 / spr) / zp
    total = jnp.sum(power[..., 1:], -1)
    b = np.floor(mesh_orders / (max_mesh_order / n_bins)).astype(int)
    for i in range(n_bins):
        sel = np.flatnonzero((b == i) & (np.arange(b.size) > 0))
        out[f"spectrum_b{i:02d}"] = jnp.log10(jnp.sum(power[..., sel], -1) / total + 1e-12)
    return out


def feature_vector(feats: dict, bin_width: float = 0.1, max_mesh_order: float = 3.5):
    """The features as one array (..., n_features), in the order of `feature_names`."""
    return jnp.stack([jnp.asarray(feats[k]) for k in feature_names(bin_width, max_mesh_order)], -1)
