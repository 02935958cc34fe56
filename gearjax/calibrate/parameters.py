"""Free parameters of a calibration: names, bounds and the sigmoid-log transform.

Groups (names as given to ``free=``):

- ``damping``: modal damping ratio, one scalar (``damping_groups=1``) or one per group
  of modes split by natural frequency (``damping_0`` .. ``damping_{k-1}``);
- ``error_scale``: one factor on all three terms of the profile errors (Eq. 14 of Cohen
  et al., Nonlinear Dyn. 2024), or ``f_Ha`` / ``f_f`` / ``random``: one factor per term;
- ``gain``: a sensor / transmission-path gain per channel (``gain_<channel>``);
- ``torque``: the brake torque [N m] of each load label (``torque_<label>``);
- ``noise``: an additive RMS floor per channel [g] (``noise_<channel>``):
  measured^2 = (gain simulated)^2 + noise^2;
- ``path``: one resonance of the transmission path per channel (the housing mode that
  carries the bearing vibration to the sensor), ``path_hz_<channel>`` [Hz],
  ``path_zeta_<channel>`` and ``path_gain_<channel>`` (its static gain relative to the
  direct path): H_c(f) = 1 + g w_c^2 / (w_c^2 - w^2 + 2 i zeta w_c w), w = 2 pi f, the
  parametric path of `gearjax.chain.MeasurementChain` (Ewins, Modal Testing, Sec. 2.3),
  applied to the record before the gain; no path (H = 1) when it is not free.

Every parameter is positive and bounded: p = exp(log lo + (log hi - log lo) sigmoid(u))
with u unconstrained (Nocedal & Wright, Numerical Optimization, 2nd ed., Sec. 17.5 on
removing bounds by a change of variables).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["FREE_GROUPS", "PATH_GROUPS", "DEFAULT_BOUNDS", "ERROR_TERMS", "FIXED_VALUES", "Parameters", "group_of",
           "expand_free", "check_free", "zeta_per_mode"]

FREE_GROUPS = ("damping", "error_scale", "f_Ha", "f_f", "random", "gain", "torque", "noise", "path")
# The parameter groups of the free group "path" (bounds and starts are given per group or name).
PATH_GROUPS = ("path_hz", "path_zeta", "path_gain")
DEFAULT_BOUNDS = {"damping": (0.002, 0.5), "error_scale": (0.01, 100.0), "f_Ha": (0.01, 100.0),
                  "f_f": (0.01, 100.0), "random": (0.01, 100.0), "gain": (1e-3, 1e3), "torque": (0.01, 1e4),
                  "noise": (1e-4, 10.0), "path_hz": (10.0, 1e5), "path_zeta": (0.005, 1.0),
                  "path_gain": (1e-3, 1e3)}
ERROR_TERMS = ("f_Ha", "f_f", "random")
# Values of the groups that are not free (torques: from the table or `torques`).
FIXED_VALUES = {"damping": 0.05, "error_scale": 1.0, "f_Ha": 1.0, "f_f": 1.0, "random": 1.0, "gain": 1.0,
                "noise": 0.0}
# A parameter this close to a bound (fraction of its log-range) is on it: held in the
# uncertainty, and the end of the damping search (`optimise.run_profile`).
ON_BOUND = 1e-3
_DEFAULT_START = {"damping": 0.05, "noise": 0.05, "torque": 10.0, "path_hz": 1000.0, "path_zeta": 0.05,
                  "path_gain": 1.0}


def group_of(name: str) -> str:
    """The group of a parameter name ("gain_input" -> "gain", "path_hz_input" -> "path_hz")."""
    for g in PATH_GROUPS + FREE_GROUPS:
        if name == g or name.startswith(g + "_"):
            return g
    return name


def check_free(free) -> tuple:
    """The free groups as a tuple (ValueError for an unknown or contradictory one)."""
    free = tuple(free)
    if not free:
        raise ValueError("free is empty; give at least one of: " + ", ".join(FREE_GROUPS))
    for g in free:
        if g not in FREE_GROUPS:
            raise ValueError(f"free = {g!r} is not one of: {', '.join(FREE_GROUPS)}")
    if "error_scale" in free and any(t in free for t in ERROR_TERMS):
        raise ValueError("free: error_scale and f_Ha/f_f/random are exclusive")
    return free


def expand_free(free, channels, labels, damping_groups: int) -> tuple:
    """Parameter names of the free groups, in order."""
    per = {"damping": ["damping"] if damping_groups == 1 else [f"damping_{i}" for i in range(damping_groups)],
           "gain": [f"gain_{c}" for c in channels], "noise": [f"noise_{c}" for c in channels],
           "torque": [f"torque_{lab}" for lab in labels],
           "path": [f"{g}_{c}" for c in channels for g in PATH_GROUPS]}
    return tuple(n for g in check_free(free) for n in per.get(g, [g]))


def zeta_per_mode(values, n_modes: int):
    """Modal damping ratios from k group values: the modes, in the system's order (by
    frequency), split into k contiguous groups of equal count; a scalar when k = 1."""
    values = jnp.atleast_1d(jnp.asarray(values, jnp.float64))
    k = values.shape[0]
    if k == 1:
        return values[0]
    groups = np.array_split(np.arange(n_modes), k)
    return jnp.concatenate([jnp.full(len(g), values[i]) for i, g in enumerate(groups)])


@dataclasses.dataclass(frozen=True)
class Parameters:
    """Names, bounds (lo, hi) and start values x0 of the free parameters (hashable: it is
    static structure of the jitted loss). `to_x(u)` / `to_u(x)` map the unconstrained
    vector u to the parameters and back (jnp in and out, traceable)."""

    names: tuple
    lo: tuple
    hi: tuple
    x0: tuple

    @classmethod
    def build(cls, names, start: Optional[dict] = None, bounds: Optional[dict] = None,
              default_start: Optional[dict] = None) -> "Parameters":
        """start / bounds: per parameter name or group name (else DEFAULT_BOUNDS and the
        defaults: damping 0.05, noise 0.05 g, torque from default_start or 10 N m, 1)."""
        start, bounds, default_start = dict(start or {}), dict(bounds or {}), dict(default_start or {})
        for k in list(start) + list(bounds):
            if k == "path":
                raise ValueError("start/bounds: give path_hz, path_zeta and path_gain (the groups of path), not path")
            if k not in names and k not in FREE_GROUPS + PATH_GROUPS:
                raise ValueError(f"start/bounds: {k!r} is not a free parameter; free: {', '.join(names)}")
        lo, hi, x0 = [], [], []
        for n in names:
            g = group_of(n)
            b = bounds.get(n, bounds.get(g, DEFAULT_BOUNDS[g]))
            b = (float(b[0]), float(b[1]))
            if not (0 < b[0] < b[1] and math.isfinite(b[1])):
                raise ValueError(f"bounds of {n} = {b} must satisfy 0 < lo < hi < inf")
            s = float(start.get(n, start.get(g, default_start.get(n, _DEFAULT_START.get(g, 1.0)))))
            if not (b[0] < s < b[1]):
                raise ValueError(f"start of {n} = {s:g} is outside its bounds ({b[0]:g}, {b[1]:g})")
            lo.append(b[0]), hi.append(b[1]), x0.append(s)
        return cls(tuple(names), tuple(lo), tuple(hi), tuple(x0))

    def _log_bounds(self):
        return jnp.log(jnp.asarray(self.lo)), jnp.log(jnp.asarray(self.hi))

    def to_x(self, u):
        a, b = self._log_bounds()
        return jnp.exp(a + (b - a) * jax.nn.sigmoid(jnp.asarray(u)))

    def to_u(self, x):
        a, b = self._log_bounds()
        p = (jnp.log(jnp.asarray(x, jnp.float64)) - a) / (b - a)
        return jnp.log(p) - jnp.log1p(-p)

    @property
    def u0(self):
        return self.to_u(jnp.asarray(self.x0))

    def on_bounds(self, x, tol: float = ON_BOUND) -> np.ndarray:
        """(p,) True where the values x sit on a bound (within tol of the log-range)."""
        lo, hi = np.log(np.asarray(self.lo)), np.log(np.asarray(self.hi))
        frac = (np.log(np.asarray(x, float)) - lo) / (hi - lo)
        return (frac < tol) | (frac > 1 - tol)

    def index(self, group: str) -> tuple:
        """Indices of the parameters of a group."""
        return tuple(i for i, n in enumerate(self.names) if group_of(n) == group)

    def values(self, u) -> dict:
        """name -> value (jnp) of the free parameters."""
        x = self.to_x(u)
        return {n: x[i] for i, n in enumerate(self.names)}

    def damping(self, u):
        """(k,) damping values of u (the fixed damping when it is not free)."""
        i = self.index("damping")
        return self.to_x(u)[jnp.asarray(i)] if i else jnp.array([FIXED_VALUES["damping"]])
