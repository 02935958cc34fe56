"""Operating profiles: the input motor's speed n(t) [rps] and the brake torque T(t) [N m].

The motor angle is prescribed (paper Eq. 1-2: the motor enters F_ex as k_t,in theta_m(t)),
so a speed profile is used through its integral, theta_m(t) = 2 pi int_0^t n(s) ds
(`SpeedProfile.angle_rev` returns int_0^t n ds in revolutions):

- `ConstantSpeed(rps)`: n t;
- `RampSpeed(start_rps, end_rps, t_start_s, t_end_s)`: a linear run-up or coast-down,
  n = n0 + (n1 - n0) clip((t - t0) / (t1 - t0), 0, 1), integrated in closed form;
- `TableSpeed(t_s, rps)`: a measured trace, linear between the points and held outside;
  its angle is the exact integral of that piecewise-linear speed (the cumulative
  trapezoid at the points, plus the partial trapezoid inside an interval).
  `TableSpeed.from_tach` builds one from a tachometer pulse train
  (`gearjax.signals.tach_edges`), `from_pulse_times` from pulse times;
- `FluctuatingSpeed(base, rms_pct, bandwidth_hz)`: base + a random fluctuation of RMS
  rms_pct % of the base's mean speed, a random-phase multisine (band-limited noise,
  equal amplitudes on a grid of `n_components` frequencies up to bandwidth_hz) or one
  sine (kind="sine"); sines integrate in closed form.

Load profiles (`ConstantLoad`, `PeriodicLoad`, `RandomLoad`) give T(t) = T_mean +
sum_k A_k sin(2 pi (f_k t + o_k r(t)) + phi_k), r(t) the motor's revolutions: a line at
a frequency f_k [Hz] or at an input-shaft order o_k (it follows the speed profile).

Time: a profile's t is the simulation time, t = 0 at the start of the settling lead;
the kept record starts at t = `Simulator.settle_s` (the first of `SimResult.t`).

Every profile is an equinox Module whose numbers are float64 array leaves: changing a
value does not recompile a jitted simulation; constructors validate (ValueError naming
the field and its valid range). Random phases: `jax.random.key(seed)` folded with a tag
(speed 1, load 2), so a speed and a load fluctuation of the same seed are independent.
"""
from __future__ import annotations

import math
import typing
from typing import Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _checks
from ..random import check_seed

__all__ = ["SpeedProfile", "ConstantSpeed", "RampSpeed", "TableSpeed", "FluctuatingSpeed",
           "LoadProfile", "ConstantLoad", "PeriodicLoad", "RandomLoad", "stack_profiles",
           "MAX_SPEED_RPS", "MAX_LOAD_NM"]

MAX_SPEED_RPS = 1000.0      # as `gearjax.dynamics.limits.check_operating_point`
MAX_LOAD_NM = 1e6
_TAG_SPEED, _TAG_LOAD = 1, 2


def _f64(v) -> jnp.ndarray:
    return jnp.asarray(v, jnp.float64)


def _host(v) -> np.ndarray:
    """A leaf as numpy (host-side checks only; a traced profile cannot be checked)."""
    try:
        return np.asarray(v, np.float64)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        raise ValueError("a traced profile cannot be validated on the host; validate it before jit") from None


# ------------------------------------------------------------------ sums of sines
class _Lines(eqx.Module):
    """sum_k a_k sin(2 pi (f_k t + o_k r) + phi_k): lines at frequencies f_k [Hz] and/or
    at orders o_k of the revolutions r (a_k in the caller's unit)."""

    amp: jnp.ndarray        # (K,)
    freq_hz: jnp.ndarray    # (K,)
    order: jnp.ndarray      # (K,)
    phase_rad: jnp.ndarray  # (K,)

    def value(self, t, rev=0.0):
        t, rev = jnp.asarray(t)[..., None], jnp.asarray(rev)[..., None]
        arg = 2.0 * jnp.pi * (self.freq_hz * t + self.order * rev) + self.phase_rad
        return jnp.sum(self.amp * jnp.sin(arg), axis=-1)

    def integral(self, t):
        """int_0^t of the frequency lines (orders 0): sum a (cos phi - cos(w t + phi)) / w."""
        w = 2.0 * jnp.pi * self.freq_hz
        t = jnp.asarray(t)[..., None]
        return jnp.sum(self.amp * (jnp.cos(self.phase_rad) - jnp.cos(w * t + self.phase_rad)) / w, axis=-1)

    def peak(self) -> float:
        """Bound of |value| (host)."""
        return float(np.sum(np.abs(_host(self.amp))))


def _random_lines(rms, bandwidth_hz: float, kind: str, n_components: int, key, tag: int) -> _Lines:
    """RMS `rms` as one sine at bandwidth_hz (kind "sine", amplitude sqrt(2) rms) or as a
    random-phase multisine: K equal lines at f_k = k B / K, k = 1..K, amplitude
    sqrt(2 / K) rms (RMS exact over the common period K / B); phases uniform on [-pi, pi)."""
    k = 1 if kind == "sine" else n_components
    f = np.full(1, bandwidth_hz) if kind == "sine" else bandwidth_hz * np.arange(1, k + 1) / k
    phase = jax.random.uniform(jax.random.fold_in(key, tag), (k,), jnp.float64, -jnp.pi, jnp.pi)
    return _Lines(amp=_f64(np.full(k, math.sqrt(2.0 / k) * rms)), freq_hz=_f64(f), order=_f64(np.zeros(k)),
                  phase_rad=phase)


def _key(seed, key):
    if key is not None:
        if seed is not None:
            raise ValueError("give one of seed or key, not both")
        return key
    return jax.random.key(check_seed(0 if seed is None else seed))


def _random_args(rms_pct, bandwidth_hz, kind, n_components):
    _checks.number("rms_pct", rms_pct, 0.0, None, unit="%")
    bw = _checks.number("bandwidth_hz", bandwidth_hz, 0.0, 1e5, lo_open=True, unit="Hz")
    _checks.choice("kind", kind, ("noise", "sine"))
    n = _checks.integer("n_components", n_components, 1, 4096)
    return bw, n


def _check_rms_pct(rms_pct, limit_pct: float, why: str) -> float:
    return _checks.number("rms_pct", rms_pct, 0.0, limit_pct, hi_open=True, unit="%", note=why)


# ------------------------------------------------------------------ speed
class SpeedProfile(eqx.Module):
    """The input motor's speed n(t) [rps] (abstract). t: simulation time [s] from the
    start of the settling lead."""

    def speed_rps(self, t):
        """n(t) [rps] (traceable)."""
        raise NotImplementedError

    def angle_rev(self, t):
        """int_0^t n(s) ds [rev] (traceable): the motor angle is 2 pi times this."""
        raise NotImplementedError

    def motor_angle_rad(self, t):
        """theta_m(t) = 2 pi int_0^t n ds [rad] (traceable)."""
        return 2.0 * jnp.pi * self.angle_rev(t)

    def bounds_rps(self) -> tuple[float, float]:
        """(min, max) of n over all t [rps] (host)."""
        raise NotImplementedError

    def mean_rps(self) -> float:
        """The reference speed of a fluctuation's percentage [rps] (host)."""
        raise NotImplementedError

    def describe(self) -> dict:
        """Plain description (JSON) for metadata."""
        raise NotImplementedError


def _speed_value(name: str, v) -> float:
    return _checks.number(name, v, 0.0, MAX_SPEED_RPS, lo_open=True, unit="rps")


@typing.final
class ConstantSpeed(SpeedProfile):
    """n(t) = rps [rps]."""

    rps: jnp.ndarray

    def __init__(self, rps):
        self.rps = _f64(_speed_value("rps", rps))

    def speed_rps(self, t):
        return self.rps + 0.0 * t

    def angle_rev(self, t):
        return self.rps * t

    def motor_angle_rad(self, t):
        """2 pi n t, in the scalar path's order of operations (the same round-off)."""
        return 2.0 * jnp.pi * self.rps * t

    def bounds_rps(self):
        v = float(_host(self.rps))
        return v, v

    def mean_rps(self):
        return float(_host(self.rps))

    def describe(self):
        return {"kind": "constant", "rps": float(_host(self.rps))}


@typing.final
class RampSpeed(SpeedProfile):
    """Linear ramp (run-up when end > start, coast-down otherwise): start_rps until
    t_start_s, end_rps from t_end_s, linear between [rps, s]; angle in closed form
    r(t) = n0 t + (n1 - n0) [tau^2 / (2 T) + max(t - t1, 0)], tau = clip(t - t0, 0, T),
    T = t1 - t0."""

    start_rps: jnp.ndarray
    end_rps: jnp.ndarray
    t_start_s: jnp.ndarray
    t_end_s: jnp.ndarray

    def __init__(self, start_rps, end_rps, t_start_s, t_end_s):
        self.start_rps = _f64(_speed_value("start_rps", start_rps))
        self.end_rps = _f64(_speed_value("end_rps", end_rps))
        t0 = _checks.number("t_start_s", t_start_s, 0.0, 1e6, unit="s")
        self.t_start_s = _f64(t0)
        self.t_end_s = _f64(_checks.number("t_end_s", t_end_s, t0, 1e6, lo_open=True, unit="s",
                                           note="after t_start_s"))

    def speed_rps(self, t):
        frac = jnp.clip((t - self.t_start_s) / (self.t_end_s - self.t_start_s), 0.0, 1.0)
        return self.start_rps + (self.end_rps - self.start_rps) * frac

    def angle_rev(self, t):
        T = self.t_end_s - self.t_start_s
        tau = jnp.clip(t - self.t_start_s, 0.0, T)
        return self.start_rps * t + (self.end_rps - self.start_rps) * (
            tau * tau / (2.0 * T) + jnp.maximum(t - self.t_end_s, 0.0))

    def bounds_rps(self):
        a, b = float(_host(self.start_rps)), float(_host(self.end_rps))
        return min(a, b), max(a, b)

    def mean_rps(self):
        """The mean over the ramp, (start + end) / 2."""
        return 0.5 * (float(_host(self.start_rps)) + float(_host(self.end_rps)))

    def describe(self):
        return {"kind": "ramp", "start_rps": float(_host(self.start_rps)), "end_rps": float(_host(self.end_rps)),
                "t_start_s": float(_host(self.t_start_s)), "t_end_s": float(_host(self.t_end_s))}


@typing.final
class TableSpeed(SpeedProfile):
    """A tabulated speed (t_s [s], rps [rps]): linear between the points, held outside.
    The angle is the exact integral of that piecewise-linear n(t): the cumulative
    trapezoid `cum_rev` at the points plus the partial trapezoid within an interval."""

    t_s: jnp.ndarray
    rps: jnp.ndarray
    cum_rev: jnp.ndarray     # int_0^{t_i} n ds at the points [rev]

    def __init__(self, t_s, rps):
        t = np.asarray(_checks.number_list("t_s", list(np.ravel(t_s)), None, 1e6, unit="s", min_len=2))
        n = np.asarray(_checks.number_list("rps", list(np.ravel(rps)), 0.0, MAX_SPEED_RPS, lo_open=True,
                                           unit="rps", min_len=2, unique=False))
        if np.shape(t_s) != np.shape(rps) or np.ndim(t_s) != 1:
            raise ValueError(f"t_s and rps must be 1-D of the same length, got shapes {np.shape(t_s)} and "
                             f"{np.shape(rps)}")
        if np.any(np.diff(t) <= 0):
            i = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
            raise ValueError(f"t_s[{i}] = {_checks.fmt(t[i])} is outside its valid range "
                             f"({_checks.fmt(t[i - 1])}, inf) s (strictly increasing)")
        cum = n[0] * t[0] + np.concatenate(([0.0], np.cumsum(0.5 * (n[1:] + n[:-1]) * np.diff(t))))
        self.t_s, self.rps, self.cum_rev = _f64(t), _f64(n), _f64(cum)

    @classmethod
    def from_pulse_times(cls, times_s, pulses_per_rev: int = 1) -> "TableSpeed":
        """From the rising-edge times [s] of a tach with pulses_per_rev pulses: the mean
        speed 1 / (ppr dt) [rps] of each interval, placed at its midpoint."""
        ppr = _checks.integer("pulses_per_rev", pulses_per_rev, 1, 100_000)
        te = np.asarray(times_s, np.float64).ravel()
        if te.size < 3:
            raise ValueError(f"times_s has {te.size} pulses; at least 3 needed (two intervals)")
        dt = np.diff(te)
        if np.any(~np.isfinite(te)) or np.any(dt <= 0):
            raise ValueError("times_s must be finite and strictly increasing")
        return cls(0.5 * (te[1:] + te[:-1]), 1.0 / (ppr * dt))

    @classmethod
    def from_tach(cls, tach, fs_hz, pulses_per_rev: int = 1, t0_s: float = 0.0, threshold=None) -> "TableSpeed":
        """From a tachometer voltage sampled at fs_hz [Hz] whose first sample is at t0_s [s]
        (e.g. `SimResult.t[0]`): edges by `gearjax.signals.tach_edges`."""
        from ..signals import tach_edges

        t0 = _checks.number("t0_s", t0_s, 0.0, 1e6, unit="s")
        return cls.from_pulse_times(t0 + tach_edges(tach, fs_hz, threshold), pulses_per_rev)

    def _interval(self, t):
        i = jnp.clip(jnp.searchsorted(self.t_s, t, side="right") - 1, 0, self.t_s.shape[-1] - 2)
        return i, self.t_s[i], self.t_s[i + 1]

    def speed_rps(self, t):
        return jnp.interp(t, self.t_s, self.rps)

    def angle_rev(self, t):
        i, ta, tb = self._interval(t)
        h = tb - ta
        d = jnp.clip(t - ta, 0.0, h)
        na, nb = self.rps[i], self.rps[i + 1]
        inside = self.cum_rev[i] + na * d + (nb - na) * d * d / (2.0 * h)
        return (inside + self.rps[0] * jnp.minimum(t - self.t_s[0], 0.0)
                + self.rps[-1] * jnp.maximum(t - self.t_s[-1], 0.0))

    def bounds_rps(self):
        n = _host(self.rps)
        return float(n.min()), float(n.max())

    def mean_rps(self):
        """Time mean over the table's span (trapezoid)."""
        c, t = _host(self.cum_rev), _host(self.t_s)
        return float((c[-1] - c[0]) / (t[-1] - t[0]))

    def describe(self):
        t, n = _host(self.t_s), _host(self.rps)
        return {"kind": "table", "n_points": int(t.size), "t_range_s": [float(t[0]), float(t[-1])],
                "rps_range": [float(n.min()), float(n.max())]}


@typing.final
class FluctuatingSpeed(SpeedProfile):
    """base + n_ref sum_k a_k sin(2 pi f_k t + phi_k) [rps]: a random fluctuation of RMS
    rms_pct % of n_ref = base.mean_rps() (the speed of a ConstantSpeed, the ramp's mean),
    band-limited to bandwidth_hz [Hz] (kind "noise": `n_components` equal lines, random
    phases) or one sine at bandwidth_hz (kind "sine"); reproducible from seed or key.
    The speed must stay positive: rms_pct < 100 min(base) / (n_ref sqrt(2 K))."""

    base: SpeedProfile
    lines: _Lines            # amplitudes in rps

    def __init__(self, base, rms_pct, bandwidth_hz, kind: str = "noise", seed: Optional[int] = None, key=None,
                 n_components: int = 32):
        if not isinstance(base, SpeedProfile):
            base = ConstantSpeed(_speed_value("base", base))
        if isinstance(base, FluctuatingSpeed):
            raise ValueError("base must not itself be a FluctuatingSpeed (give one fluctuation)")
        bw, n = _random_args(rms_pct, bandwidth_hz, kind, n_components)
        k = 1 if kind == "sine" else n
        ref = base.mean_rps()
        lo, hi = base.bounds_rps()
        rms_pct = _check_rms_pct(rms_pct, 100.0 * lo / (ref * math.sqrt(2.0 * k)), "the speed stays positive")
        lines = _random_lines(ref * rms_pct / 100.0, bw, kind, n, _key(seed, key), _TAG_SPEED)
        if hi + lines.peak() > MAX_SPEED_RPS:
            raise ValueError(f"rms_pct = {_checks.fmt(rms_pct)} is outside its valid range: the peak speed "
                             f"{hi + lines.peak():g} rps exceeds {MAX_SPEED_RPS:g} rps")
        self.base, self.lines = base, lines

    def speed_rps(self, t):
        return self.base.speed_rps(t) + self.lines.value(t)

    def angle_rev(self, t):
        return self.base.angle_rev(t) + self.lines.integral(t)

    def bounds_rps(self):
        lo, hi = self.base.bounds_rps()
        p = self.lines.peak()
        return lo - p, hi + p

    def mean_rps(self):
        return self.base.mean_rps()

    def describe(self):
        return {"kind": "fluctuating", "base": self.base.describe(),
                "rms_rps": float(np.sqrt(0.5 * np.sum(_host(self.lines.amp) ** 2))),
                "n_lines": int(_host(self.lines.amp).size), "max_freq_hz": float(_host(self.lines.freq_hz).max())}


# ------------------------------------------------------------------ load
class LoadProfile(eqx.Module):
    """Brake torque T(t) = mean_nm + lines(t, r(t)) [N m] (see the module doc)."""

    mean_nm: jnp.ndarray
    lines: _Lines

    def torque_nm(self, t, angle_rev):
        """T [N m] at time t [s] and motor revolutions angle_rev (traceable)."""
        return self.mean_nm + self.lines.value(t, angle_rev)

    def bounds_nm(self) -> tuple[float, float]:
        m = float(_host(self.mean_nm))
        p = self.lines.peak()
        return m - p, m + p

    def describe(self) -> dict:
        raise NotImplementedError


def _mean_load(v) -> float:
    return _checks.number("mean_nm", v, 0.0, MAX_LOAD_NM, unit="N m")


def _empty_lines() -> _Lines:
    z = _f64(np.zeros(0))
    return _Lines(amp=z, freq_hz=z, order=z, phase_rad=z)


@typing.final
class ConstantLoad(LoadProfile):
    """T(t) = load_nm [N m]."""

    def __init__(self, load_nm):
        self.mean_nm = _f64(_checks.number("load_nm", load_nm, 0.0, MAX_LOAD_NM, unit="N m"))
        self.lines = _empty_lines()

    def describe(self):
        return {"kind": "constant", "load_nm": float(_host(self.mean_nm))}


@typing.final
class PeriodicLoad(LoadProfile):
    """T(t) = mean_nm + amplitude_nm sin(2 pi f t + phi) (freq_hz [Hz]) or
    mean_nm + amplitude_nm sin(2 pi o r(t) + phi) (order o of the input shaft, r its
    revolutions: the line follows the speed profile); phase_deg [deg] at t = 0. The
    torque stays >= 0 (a brake): amplitude_nm <= mean_nm."""

    def __init__(self, mean_nm, amplitude_nm, freq_hz=None, order=None, phase_deg=0.0):
        m = _mean_load(mean_nm)
        a = _checks.number("amplitude_nm", amplitude_nm, 0.0, m, unit="N m", note="up to mean_nm")
        if (freq_hz is None) == (order is None):
            raise ValueError("give exactly one of freq_hz or order")
        f = _checks.number("freq_hz", freq_hz, 0.0, 1e5, lo_open=True, unit="Hz", optional=True)
        o = _checks.number("order", order, 0.0, 1e4, lo_open=True, optional=True)
        ph = _checks.number("phase_deg", phase_deg, -360.0, 360.0, unit="deg")
        self.mean_nm = _f64(m)
        self.lines = _Lines(amp=_f64([a]), freq_hz=_f64([0.0 if f is None else f]),
                            order=_f64([0.0 if o is None else o]), phase_rad=_f64([math.radians(ph)]))

    def describe(self):
        L = self.lines
        return {"kind": "periodic", "mean_nm": float(_host(self.mean_nm)), "amplitude_nm": float(_host(L.amp)[0]),
                "freq_hz": float(_host(L.freq_hz)[0]), "order": float(_host(L.order)[0]),
                "phase_deg": math.degrees(float(_host(L.phase_rad)[0]))}


@typing.final
class RandomLoad(LoadProfile):
    """T(t) = mean_nm + a random fluctuation of RMS rms_pct % of mean_nm, band-limited to
    bandwidth_hz [Hz] (as `FluctuatingSpeed`: kind "noise" or "sine"); the torque stays
    >= 0: rms_pct <= 100 / sqrt(2 K)."""

    def __init__(self, mean_nm, rms_pct, bandwidth_hz, kind: str = "noise", seed: Optional[int] = None, key=None,
                 n_components: int = 32):
        m = _mean_load(mean_nm)
        bw, n = _random_args(rms_pct, bandwidth_hz, kind, n_components)
        k = 1 if kind == "sine" else n
        rms_pct = _checks.number("rms_pct", rms_pct, 0.0, 100.0 / math.sqrt(2.0 * k), unit="%",
                                 note="the torque stays >= 0")
        self.mean_nm = _f64(m)
        self.lines = _random_lines(m * rms_pct / 100.0, bw, kind, n, _key(seed, key), _TAG_LOAD)

    def describe(self):
        L = self.lines
        return {"kind": "random", "mean_nm": float(_host(self.mean_nm)),
                "rms_nm": float(np.sqrt(0.5 * np.sum(_host(L.amp) ** 2))), "n_lines": int(_host(L.amp).size),
                "max_freq_hz": float(_host(L.freq_hz).max())}


# ------------------------------------------------------------------ batches
def stack_profiles(profiles):
    """One profile pytree with a leading batch axis from a list of profiles of the same
    class and sizes (for `Simulator.run_batch`)."""
    profiles = list(profiles)
    if not profiles:
        raise ValueError("profiles is empty")
    kinds = {type(p) for p in profiles}
    if len(kinds) != 1 or not issubclass(kinds.pop(), (SpeedProfile, LoadProfile)):
        raise ValueError("profiles must all be speed profiles or load profiles of one class")
    shapes = {tuple(np.shape(x) for x in jax.tree_util.tree_leaves(p)) for p in profiles}
    if len(shapes) != 1:
        raise ValueError("profiles must have the same sizes (table points, lines) to be stacked")
    return jax.tree_util.tree_map(lambda *x: jnp.stack(x), *profiles)


def is_speed_profile(v) -> bool:
    return isinstance(v, SpeedProfile)


def is_load_profile(v) -> bool:
    return isinstance(v, LoadProfile)
