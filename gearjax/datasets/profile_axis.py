"""Speed and load profiles of dataset samples (the spec's profile axes).

Spec keys (each a grid list or a distribution table, stored as per-sample labels; the
names and meanings of `gearjax simulate`'s options, `gearjax.dynamics.speed`):

- `speed_end_rps` [rps]: a run-up or coast-down, `RampSpeed` from the sample's
  `speeds_rps` to this speed, linear over the kept record (from the end of the settle to
  the end of the record; constant at `speeds_rps` during the settle);
- `speed_fluct_pct` [% of the mean speed] and `speed_fluct_bw_hz` [Hz] (default 10):
  `FluctuatingSpeed`, a random-phase multisine of 32 lines up to the bandwidth, RMS
  speed_fluct_pct % (on top of the ramp when both are given);
- `load_fluct_pct` [% of the sample's `loads_nm`]: with `load_fluct_order` [per input
  revolution] or `load_fluct_hz` [Hz], the amplitude of a `PeriodicLoad` (phase 0 at
  t = 0); else the RMS of a `RandomLoad` of bandwidth `load_fluct_bw_hz` [Hz] (default 10).

The random phases of sample g come from fold_in(draw_keys(seed, [g]), PROFILE_STREAM)
(speed and load fold in their own tags, `gearjax.dynamics.speed`), so they depend on
(seed, g) only. Profiles need method = "etdrk4" (the Simulator's solver): the modal
solver linearises about a constant rotation (`gearjax.dynamics.modal`). Every bound is
checked when the spec is built, at the worst corner of the axes' ranges.
"""
from __future__ import annotations

import math

import jax
import numpy as np

__all__ = ["PROFILE_AXES", "PROFILE_STREAM", "check_profiles", "operating_lanes", "N_LINES"]

#: key -> (valid range lo, hi, lo_open, unit), as `spec.EXTRA_AXES`
PROFILE_AXES = {"speed_end_rps": (0.0, 1000.0, True, "rps"), "speed_fluct_pct": (0.0, 100.0, False, "%"),
                "speed_fluct_bw_hz": (0.0, 1e5, True, "Hz"), "load_fluct_pct": (0.0, 100.0, False, "%"),
                "load_fluct_order": (0.0, 1e4, True, ""), "load_fluct_hz": (0.0, 1e5, True, "Hz"),
                "load_fluct_bw_hz": (0.0, 1e5, True, "Hz")}
PROFILE_STREAM = 0x70726F66      # "prof"
N_LINES = 32                     # lines of a random fluctuation (`FluctuatingSpeed` / `RandomLoad` default)
DEFAULT_BW_HZ = 10.0
_PEAK = math.sqrt(2.0 * N_LINES)  # peak / RMS of N equal lines


def _span(v):
    """(smallest, largest) value of a grid or a random axis."""
    from .axes import RandomAxis

    return v.bounds if isinstance(v, RandomAxis) else (min(v), max(v))


def check_profiles(s) -> tuple:
    """Cross-checks of the profile keys of spec `s` (ValueError naming the key); returns
    the (largest speed [rps], largest torque [N m]) the profiles reach, for the sampling
    check."""
    given = [k for k in PROFILE_AXES if getattr(s, k) is not None]
    s_lo, s_hi = _span(s.speeds_rps)
    l_hi = _span(s.loads_nm)[1]
    if not given:
        return s_hi, l_hi
    if s.method != "etdrk4":
        raise ValueError(f"{given[0]}: speed and load profiles need method = 'etdrk4' (the modal solver "
                         f"linearises about a constant rotation)")
    if s.speed_fluct_bw_hz is not None and s.speed_fluct_pct is None:
        raise ValueError("speed_fluct_bw_hz: needs speed_fluct_pct")
    if s.load_fluct_pct is None:
        for k in ("load_fluct_order", "load_fluct_hz", "load_fluct_bw_hz"):
            if getattr(s, k) is not None:
                raise ValueError(f"{k}: needs load_fluct_pct")
    periodic = s.load_fluct_order is not None or s.load_fluct_hz is not None
    if s.load_fluct_order is not None and s.load_fluct_hz is not None:
        raise ValueError("load_fluct_hz: give load_fluct_order or load_fluct_hz, not both")
    if periodic and s.load_fluct_bw_hz is not None:
        raise ValueError("load_fluct_bw_hz: a periodic load (load_fluct_order / load_fluct_hz) has no bandwidth")
    e_lo, e_hi = _span(s.speed_end_rps) if s.speed_end_rps is not None else (s_lo, s_hi)
    top = max(s_hi, e_hi)
    if s.speed_fluct_pct is not None:
        # FluctuatingSpeed: peak = sqrt(2 K) rms must stay below the base's minimum speed,
        # rms_pct < 100 min(a, b) / (mean(a, b) sqrt(2 K)), worst at a corner of the ranges
        ratio = min(2 * min(a, b) / (a + b) for a in (s_lo, s_hi) for b in (e_lo, e_hi))
        limit = 100.0 * ratio / _PEAK
        p_hi = _span(s.speed_fluct_pct)[1]
        if p_hi >= limit:
            raise ValueError(f"speed_fluct_pct = {p_hi:g} is outside its valid range [0, {limit:.4g}) % (the speed "
                             f"stays positive: {N_LINES} lines of peak {_PEAK:g} x RMS at the lowest speed)")
        top = max(s_hi, e_hi) + _PEAK * (s_hi + e_hi) / 2 * p_hi / 100.0
    if s.load_fluct_pct is not None:
        p_hi = _span(s.load_fluct_pct)[1]
        limit = 100.0 if periodic else 100.0 / _PEAK
        if p_hi > limit:
            raise ValueError(f"load_fluct_pct = {p_hi:g} is outside its valid range [0, {limit:.4g}] % (the torque "
                             f"stays >= 0{'' if periodic else f': {N_LINES} lines of peak {_PEAK:g} x RMS'})")
        l_hi = l_hi * (1.0 + (1.0 if periodic else _PEAK) * p_hi / 100.0)
    return top, l_hi


def _col(L, key, default=None):
    return np.asarray(L[key], np.float64) if key in L else np.full(len(L["sample"]), default, np.float64)


def operating_lanes(spec, sim, L: dict, keys):
    """(speed, load) of a block's lanes: (W,) float64 arrays where the spec has no profile
    keys, else lists of W profiles (`Simulator.run_batch` stacks them)."""
    import jax.numpy as jnp

    from ..dynamics import speed as P

    sp, ld = np.asarray(L["speed_rps"], np.float64), np.asarray(L["load_nm"], np.float64)
    W = len(sp)
    has_speed = "speed_end_rps" in L or "speed_fluct_pct" in L
    has_load = "load_fluct_pct" in L
    if not (has_speed or has_load):
        return jnp.asarray(sp), jnp.asarray(ld)
    pkeys = jax.vmap(lambda k: jax.random.fold_in(k, PROFILE_STREAM))(keys)
    speed, load = jnp.asarray(sp), jnp.asarray(ld)
    if has_speed:
        t0 = float(sim.settle_s)
        t1 = t0 + float(spec.duration_s)
        end, pct, bw = _col(L, "speed_end_rps"), _col(L, "speed_fluct_pct"), _col(L, "speed_fluct_bw_hz", DEFAULT_BW_HZ)
        speed = []
        for i in range(W):
            base = P.RampSpeed(sp[i], end[i], t0, t1) if "speed_end_rps" in L else P.ConstantSpeed(sp[i])
            if "speed_fluct_pct" in L:
                base = P.FluctuatingSpeed(base, pct[i], bw[i], key=pkeys[i], n_components=N_LINES)
            speed.append(base)
    if has_load:
        pct, bw = _col(L, "load_fluct_pct"), _col(L, "load_fluct_bw_hz", DEFAULT_BW_HZ)
        order, hz = L.get("load_fluct_order"), L.get("load_fluct_hz")
        load = []
        for i in range(W):
            if order is not None or hz is not None:
                load.append(P.PeriodicLoad(ld[i], ld[i] * pct[i] / 100.0,
                                           freq_hz=None if hz is None else float(hz[i]),
                                           order=None if order is None else float(order[i])))
            else:
                load.append(P.RandomLoad(ld[i], pct[i], bw[i], key=pkeys[i], n_components=N_LINES))
    return speed, load
