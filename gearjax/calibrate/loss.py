"""The calibration loss as a function of the parameters and the basis statistics.

Predictions per operating point p and channel c, from the combination coefficients c_p
of the basis (`gearjax.calibrate.basis`), the transmission path H_c (free group "path":
one resonance per channel, `gearjax.chain.MeasurementChain`'s parametric path; else
H = 1), the gains g_c and the noise floors n_c: RMS^2 = g_c^2 mean_draws(P_H(c_p)) + n_c^2
(draws power-averaged; P_H the band power of the combination through H) and order
amplitude A = g_c sqrt(mean_draws |A_H(c_p)|^2) (`Spectra.moments`). The loss is the
mean squared log-RMS residual over (point, channel) plus the mean over order targets of
`order_weight` (per order) times the squared log-amplitude residual (scaled to the same
count). With `rms_without_orders` the RMS leaves out those orders' lines, mean square
mean_draws |A_H|^2 / 2 each (the measured ones: amp^2 / 2), before the gain and the floor.
"""
from __future__ import annotations

from typing import Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..chain import ChainParams, MeasurementChain, Resonance
from .basis import Spectra
from .parameters import ERROR_TERMS, FIXED_VALUES, Parameters
from .targets import Targets

__all__ = ["Objective", "objective_value_and_grad", "path_response"]

# The transmission path's form (values are traced: `path_response`).
_PATH = MeasurementChain(resonances=(Resonance(1000.0),), direct_gain=1.0)


def path_response(freq_hz, hz, zeta, gain):
    """H(f) (F,) of a path with one resonance (hz [Hz], zeta, gain: its static gain
    relative to the direct path's 1), traceable: `MeasurementChain.path_response`."""
    one = jnp.ones(1)
    p = ChainParams(freq_hz=hz * one, zeta=zeta * one, gain=gain * one, direct_gain=jnp.asarray(1.0),
                    snr_db=jnp.asarray(jnp.nan))
    return _PATH.path_response(freq_hz, p)


class Objective(eqx.Module):
    """Targets + parameter transforms: pure functions of the unconstrained vector u and
    the basis statistics (`Spectra`). A pytree: new targets of the same layout reuse the
    compiled loss."""

    log_rms: jnp.ndarray                  # (N_rms,) present targets, flattened (point, channel)
    log_amp: jnp.ndarray                  # (N_amp,) present order targets, flattened
    loads: object                         # (P,) fixed brake torques [N m], or None (free torques)
    params: Parameters = eqx.field(static=True)
    channels: tuple = eqx.field(static=True)
    labels: tuple = eqx.field(static=True)
    point_speed: tuple = eqx.field(static=True)
    point_label: tuple = eqx.field(static=True)
    rms_index: tuple = eqx.field(static=True)
    amp_index: tuple = eqx.field(static=True)
    split_terms: bool = eqx.field(static=True)
    order_weight: tuple = eqx.field(static=True)         # per order
    held_torques: tuple = eqx.field(static=True)         # (label, N m) pairs held fixed (free torque)
    rms_without: tuple = eqx.field(static=True)          # positions of the orders taken out of the RMS

    def __init__(self, targets: Targets, params: Parameters, split_terms: bool, order_weight: float = 1.0,
                 held_torques: Optional[dict] = None):
        m, ma = np.isfinite(targets.log_rms).ravel(), np.isfinite(targets.log_amp).ravel()
        self.log_rms = jnp.asarray(targets.log_rms.ravel()[m])
        self.log_amp = jnp.asarray(targets.log_amp.ravel()[ma])
        self.loads = None if targets.loads is None else jnp.asarray(targets.loads, jnp.float64)
        self.params = params
        self.channels = targets.channels
        self.labels = targets.labels
        self.point_speed = tuple(int(i) for i in targets.point_speed)
        self.point_label = tuple(int(i) for i in targets.point_label)
        self.rms_index = tuple(int(i) for i in np.flatnonzero(m))
        self.amp_index = tuple(int(i) for i in np.flatnonzero(ma))
        self.split_terms = bool(split_terms)
        ow = order_weight if isinstance(order_weight, (tuple, list)) else (order_weight,) * len(targets.orders)
        self.order_weight = tuple(float(w) for w in ow)
        self.held_torques = tuple(sorted((str(k), float(t)) for k, t in (held_torques or {}).items()))
        self.rms_without = tuple(targets.orders.index(k) for k in targets.rms_without)

    @property
    def n_rms(self) -> int:
        return len(self.rms_index)

    def coefficients(self, v: dict):
        """(P, nb) combination coefficients of the basis and (C,) gains."""
        if self.loads is None:
            held = dict(self.held_torques)
            tq = jnp.stack([jnp.asarray(held[lab]) if lab in held else v[f"torque_{lab}"] for lab in self.labels])
            L = tq[jnp.asarray(self.point_label)]
        else:
            L = self.loads
        n = L.shape[0]
        terms = ERROR_TERMS if self.split_terms else ("error_scale",)
        cols = [L] + [jnp.full(n, v.get(t, FIXED_VALUES[t])) for t in terms]
        c = jnp.stack([1.0 - sum(cols)] + cols, axis=1)            # y = b0 + sum_k c_k (b_k - b0)
        g = jnp.stack([jnp.asarray(v.get(f"gain_{ch}", FIXED_VALUES["gain"])) for ch in self.channels])
        return c, g

    def noise(self, v: dict):
        """(C,) additive RMS floor per channel [g]."""
        return jnp.stack([jnp.asarray(v.get(f"noise_{ch}", FIXED_VALUES["noise"])) for ch in self.channels])

    def path(self, v: dict, freq_hz):
        """(C, F) transmission path per channel, or None (H = 1) when "path" is not free."""
        if f"path_hz_{self.channels[0]}" not in v:
            return None
        return jnp.stack([path_response(freq_hz, v[f"path_hz_{ch}"], v[f"path_zeta_{ch}"], v[f"path_gain_{ch}"])
                          for ch in self.channels])

    def predictions(self, u, st: Spectra):
        """log RMS (P, C) and log order amplitudes (P, C, O) of the points."""
        return self.predictions_x(self.params.to_x(u), st)

    def predictions_x(self, x, st: Spectra, orders=None):
        """`predictions` of the parameter values x (order `params.names`) themselves;
        orders: positions of the orders to predict (default all; (): log_amp None)."""
        v = {n: x[i] for i, n in enumerate(self.params.names)}
        c, g = self.coefficients(v)
        speed, H = jnp.asarray(self.point_speed), self.path(v, st.freq_hz)
        if self.rms_without:              # the lines' mean square |A|^2 / 2 out of the band power
            want = tuple(range(len(self.order_weight))) if orders is None else tuple(orders)
            need = tuple(sorted(set(want) | set(self.rms_without)))
            pw, amp_all = st.moments(c, speed, H, need)
            a2 = (jnp.abs(amp_all) ** 2).mean(axis=1)
            pw = pw - 0.5 * sum(a2[..., need.index(o)] for o in self.rms_without)
            amp = amp_all[..., jnp.asarray([need.index(o) for o in want], dtype=int)] if want else None
        else:
            pw, amp = st.moments(c, speed, H, orders)
        log_rms = 0.5 * jnp.log(g[None] ** 2 * pw + self.noise(v)[None] ** 2)
        if amp is None:
            return log_rms, None
        log_amp = 0.5 * jnp.log((jnp.abs(amp) ** 2).mean(axis=1) + 1e-300) + jnp.log(g)[None, :, None]
        return log_rms, log_amp

    def residuals(self, u, st: Spectra):
        """Residuals: log-RMS ones (model - measured), then the weighted order ones."""
        return self.residuals_x(self.params.to_x(u), st)

    def residuals_x(self, x, st: Spectra, fitted_only: bool = False):
        """`residuals` of the parameter values x themselves (smooth where x sits on a bound,
        where the sigmoid-log map of u is singular); fitted_only: without the order
        residuals of weight 0 (they add nothing to the loss), whose orders are then not
        computed."""
        n_o = len(self.order_weight)
        orders = tuple(o for o in range(n_o) if self.order_weight[o] > 0) if fitted_only else tuple(range(n_o))
        lr, la = self.predictions_x(x, st, orders if self.amp_index else ())
        r = lr.ravel()[jnp.asarray(self.rms_index, dtype=int)] - self.log_rms
        keep = [k for k, i in enumerate(self.amp_index) if i % n_o in orders]
        if not keep:
            return r
        idx = [self.amp_index[k] for k in keep]
        w = np.sqrt(np.array([self.order_weight[i % n_o] for i in idx]) * self.n_rms / len(self.amp_index))
        pos = np.array([(i // n_o) * len(orders) + orders.index(i % n_o) for i in idx])      # in (P, C, orders)
        ra = la.reshape(-1)[jnp.asarray(pos)] - self.log_amp[jnp.asarray(keep)]
        return jnp.concatenate([r, w * ra])

    def loss(self, u, st: Spectra):
        """Sum of squared residuals / the number of RMS targets (orders of weight 0 not computed)."""
        r = self.residuals_x(self.params.to_x(u), st, fitted_only=True)
        return jnp.sum(r ** 2) / self.n_rms


@eqx.filter_jit
def objective_value_and_grad(objective: Objective, u, st: Spectra):
    """(loss, (dloss/du, dloss/dst)) for fixed basis statistics (no solves)."""
    return jax.value_and_grad(objective.loss, argnums=(0, 1))(u, st)
