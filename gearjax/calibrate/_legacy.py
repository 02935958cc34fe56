"""Calibration of the simulator to measured vibration levels (issue 7).

Free parameters (names as given to ``free=``):

- ``damping``: modal damping ratio, one scalar (``damping_groups=1``) or one per group
  of modes split by natural frequency (``damping_0`` .. ``damping_{k-1}``);
- ``error_scale``: one factor on all three terms of the profile errors (Eq. 14), or
  ``f_Ha`` / ``f_f`` / ``random``: separate factors on each term;
- ``gain``: a sensor / transmission-path gain per channel (``gain_<channel>``);
- ``torque``: the brake torque [N m] of each load label (``torque_<label>``).

Every parameter is positive and bounded: p = exp(log lo + (log hi - log lo) sigmoid(u))
with u unconstrained (a start outside (lo, hi) raises ValueError naming it).

Method. With ``phase="nominal"`` the model is linear time-varying, so a signal is an
exact superposition y = b0 + L b1 + sum_k s_k b_{2+k} of basis responses computed once
per damping value: b0 (no load, no errors: the drag of the modal damping on the rigid
rotation), b1 (1 N m, no errors) and one per error term (scale 1, no load), for the
same profile-error draws at every point (common random numbers: fixed keys). The
mean-removed RMS^2 of any combination is then c^T G c with the Gram matrix G of the
basis (optionally band-limited with an FFT mask), and mesh-order amplitudes are
|c^T P| with P the Hann-windowed Fourier projections of the basis at order x nominal
speed. Gains, error scales and torques therefore cost no solves; only damping does.
The loss is the mean squared log-RMS residual over (operating point, channel), plus
``order_weight`` times that of log order amplitudes; draws are power-averaged.

Optimisers (``method``): "adam" (optax.adam on all parameters jointly, default),
"lbfgs" (optax.lbfgs jointly) and "profile" (variable projection: the non-damping
parameters are solved by optax.lbfgs for each damping value at no solve cost, the
damping by optax.lbfgs on the profiled loss, its gradient by the envelope theorem).
All three use early stopping on the relative loss decrease.

Uncertainty: Gauss-Newton at the optimum. J = d residuals / d parameters (AD for all
but damping; central differences of the basis for damping, as the diffrax loop has no
forward mode), covariance s^2 (J^T J)^-1 with s^2 = SSR / (N - p) (no covariance when
N <= p), standard errors, and the condition number of J^T J in log-parameters (scale
free; > 1e8 flags a parameter combination the data do not determine).
"""
from __future__ import annotations

import dataclasses
import functools
import json
import math
import time
from pathlib import Path
from typing import Optional, Sequence, Union

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from .. import __version__
from .._interp import rfft_power_weights

__all__ = ["CalibrationConfig", "CalibrationProblem", "CalibrationResult", "load_measured", "calibrate",
           "predict_rms", "FREE_GROUPS", "DEFAULT_BOUNDS"]

FREE_GROUPS = ("damping", "error_scale", "f_Ha", "f_f", "random", "gain", "torque", "noise")
# noise: an additive RMS floor per channel [g] (background vibration and electrical noise
# that the gear model does not produce): measured^2 = (gain * simulated)^2 + noise^2.
DEFAULT_BOUNDS = {"damping": (0.002, 0.5), "error_scale": (0.01, 100.0), "f_Ha": (0.01, 100.0),
                  "f_f": (0.01, 100.0), "random": (0.01, 100.0), "gain": (1e-3, 1e3), "torque": (0.01, 1e4),
                  "noise": (1e-4, 10.0)}
ERROR_TERMS = ("f_Ha", "f_f", "random")
_SPEED_COLS = ("nominal_speed_hz", "speed_rps", "speed_hz")


# ============================================================== measured data
def load_measured(table: Union[str, Path, pd.DataFrame], channels: Optional[Sequence[str]] = None,
                  orders: Sequence[float] = ()) -> pd.DataFrame:
    """Validated measured table, one row per (speed, load, channel) (repeats averaged in
    log). Columns: a speed (nominal_speed_hz, speed_rps or speed_hz) [rps], a load
    (load_nm [N m] and/or load_label), channel, rms_g > 0, optionally amp_o<K> [g]."""
    if isinstance(table, (str, Path)):
        p = Path(table)
        if not p.is_file():
            raise FileNotFoundError(f"measured table not found: {p}")
        df = pd.read_csv(p, comment="#")
    elif isinstance(table, pd.DataFrame):
        df = table.copy()
    else:
        raise ValueError(f"measured must be a CSV path or a DataFrame, got {type(table).__name__}")
    sc = next((c for c in _SPEED_COLS if c in df.columns), None)
    if sc is None:
        raise ValueError(f"measured table: missing column speed (one of {', '.join(_SPEED_COLS)})")
    for c in ("channel", "rms_g"):
        if c not in df.columns:
            raise ValueError(f"measured table: missing column {c!r}")
    if "load_nm" not in df.columns and "load_label" not in df.columns:
        raise ValueError("measured table: missing column load (load_nm or load_label)")
    if len(df) == 0:
        raise ValueError("measured table: no rows")
    df = df.rename(columns={sc: "speed_rps"})
    for c in ["speed_rps", "rms_g"] + (["load_nm"] if "load_nm" in df.columns else []):
        df[c] = pd.to_numeric(df[c], errors="coerce")
    bad = df[~np.isfinite(df["speed_rps"]) | (df["speed_rps"] <= 0)]
    if len(bad):
        raise ValueError(f"measured table: speed {bad['speed_rps'].iloc[0]!r} is outside its valid range (0, inf)")
    bad = df[~np.isfinite(df["rms_g"]) | (df["rms_g"] <= 0)]
    if len(bad):
        raise ValueError(f"measured table: rms_g = {bad['rms_g'].iloc[0]!r} (row {bad.index[0]}) is outside "
                         "its valid range (0, inf)")
    if "load_nm" in df.columns:
        bad = df[~np.isfinite(df["load_nm"]) | (df["load_nm"] < 0)]
        if len(bad):
            raise ValueError(f"measured table: load_nm = {bad['load_nm'].iloc[0]!r} is outside its valid range [0, inf)")
    if "load_label" not in df.columns:
        df["load_label"] = [f"{v:g}Nm" for v in df["load_nm"]]
    df["load_label"] = df["load_label"].astype(str)
    df["channel"] = df["channel"].astype(str)
    if channels is not None:
        missing = sorted(set(channels) - set(df["channel"]))
        if missing:
            raise ValueError(f"measured table: channel {missing[0]!r} has no rows")
        df = df[df["channel"].isin(channels)]
    amp_cols = []
    for k in orders:
        c = f"amp_o{k:g}"
        if c not in df.columns:
            raise ValueError(f"measured table: missing column {c!r} (order target {k:g})")
        df[c] = pd.to_numeric(df[c], errors="coerce")
        if not np.all(np.isfinite(df[c]) & (df[c] > 0)):
            raise ValueError(f"measured table: {c} must be > 0")
        amp_cols.append(c)
    keys = ["speed_rps", "load_label", "channel"]
    agg = {"rms_g": lambda v: float(np.exp(np.mean(np.log(v))))}
    for c in amp_cols:
        agg[c] = lambda v: float(np.exp(np.mean(np.log(v))))
    if "load_nm" in df.columns:
        agg["load_nm"] = "mean"
    out = df.groupby(keys, sort=True).agg(agg).reset_index()
    return out


# ============================================================== configuration
@dataclasses.dataclass(frozen=True)
class CalibrationConfig:
    """Numerics and assumptions of a calibration (validated by `CalibrationProblem`).

    torques: N m per load label (used when the table has no load_nm and torque is not
    free, and as the start of free torques); start / bounds: per parameter name or
    group name; orders: input-shaft orders whose amplitudes are targets (amp_o<K>).
    """

    preset: str = "khk"
    free: tuple = ("damping", "error_scale", "gain")
    channels: Optional[tuple] = None
    grade: int = 7
    source: str = "bgu"
    fs_hz: float = 40_000.0
    duration_s: float = 0.04
    settle_s: float = 0.04
    max_step_us: float = 10.0
    draws: int = 2
    seed: int = 0
    damping_groups: int = 1
    torques: Optional[dict] = None
    start: Optional[dict] = None
    bounds: Optional[dict] = None
    band_hz: Optional[tuple] = None
    orders: tuple = ()
    order_weight: float = 1.0
    method: str = "adam"
    learning_rate: float = 0.05
    max_iter: int = 300
    tol: float = 1e-9
    patience: int = 10
    progress: bool = True


def _expand_free(free, channels, labels, groups):
    names = []
    for g in free:
        if g not in FREE_GROUPS:
            raise ValueError(f"free parameter {g!r} does not exist; valid: {', '.join(FREE_GROUPS)}")
    if "error_scale" in free and any(t in free for t in ERROR_TERMS):
        raise ValueError("free: error_scale and f_Ha/f_f/random are exclusive")
    for g in free:
        if g == "damping":
            names += ["damping"] if groups == 1 else [f"damping_{i}" for i in range(groups)]
        elif g == "gain":
            names += [f"gain_{c}" for c in channels]
        elif g == "noise":
            names += [f"noise_{c}" for c in channels]
        elif g == "torque":
            names += [f"torque_{lab}" for lab in labels]
        else:
            names.append(g)
    return names


def _group(name):
    for g in FREE_GROUPS:
        if name == g or name.startswith(g + "_"):
            return g
    return name


# ============================================================== the problem
class CalibrationProblem:
    """Measured targets + simulator basis + parameter transforms; `loss(u)` is a pure,
    differentiable function of the unconstrained vector u (order `self.names`)."""

    def __init__(self, measured, config: CalibrationConfig = CalibrationConfig()):
        from ..mesh.deviations import ProfileErrorSpec
        from ..dynamics.simulate import Simulator, default_channels
        from ..presets import get_train

        cfg = config
        if cfg.method not in ("adam", "lbfgs", "profile"):
            raise ValueError(f"method = {cfg.method!r} must be 'adam', 'lbfgs' or 'profile'")
        for nm in ("draws", "damping_groups", "max_iter", "patience"):
            v = getattr(cfg, nm)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{nm} = {v!r} is outside its valid range [1, inf)")
        self.cfg = cfg
        free = tuple(cfg.free)
        for g in free:
            if g not in FREE_GROUPS:
                raise ValueError(f"free parameter {g!r} does not exist; valid: {', '.join(FREE_GROUPS)}")
        train = get_train(cfg.preset)
        chans = tuple(cfg.channels) if cfg.channels is not None else None
        df = load_measured(measured, chans, cfg.orders)
        if chans is None:
            chans = tuple(c for c in default_channels(train) if c in set(df["channel"])) \
                or tuple(sorted(set(df["channel"])))
            df = df[df["channel"].isin(chans)]
        self.channels = chans
        self._set_targets(df, free)
        # parameters
        self.names = _expand_free(free, chans, self.labels, cfg.damping_groups)
        self._split_terms = any(t in free for t in ERROR_TERMS)
        self.nb = 2 + (3 if self._split_terms else 1)
        start = self._default_start(df)
        user_start = dict(cfg.start or {})
        user_bounds = dict(cfg.bounds or {})
        for k in list(user_start) + list(user_bounds):
            if k not in self.names and k not in FREE_GROUPS:
                raise ValueError(f"start/bounds: free parameter {k!r} does not exist; free: {', '.join(self.names)}")
        lo, hi, x0 = [], [], []
        for n in self.names:
            g = _group(n)
            b = user_bounds.get(n, user_bounds.get(g, DEFAULT_BOUNDS[g]))
            s = float(user_start.get(n, user_start.get(g, start[n])))
            b = (float(b[0]), float(b[1]))
            if not (0 < b[0] < b[1] and math.isfinite(b[1])):
                raise ValueError(f"bounds of {n} = {b} must satisfy 0 < lo < hi < inf")
            if not (b[0] < s < b[1]):
                raise ValueError(f"start of {n} = {s:g} is outside its bounds ({b[0]:g}, {b[1]:g})")
            lo.append(b[0]); hi.append(b[1]); x0.append(s)
        self.lo, self.hi = np.array(lo), np.array(hi)
        self.x0 = np.array(x0)
        self.u0 = self.to_u(self.x0)
        self.fixed = self._fixed_values()
        # simulator and the fixed basis excitations (common random numbers)
        self.sim = _cached_sim(cfg.preset, float(cfg.fs_hz), float(cfg.duration_s), float(cfg.settle_s),
                               float(cfg.max_step_us), tuple(chans))
        for s in self.speeds:
            self.sim.check_operating_point(s, 0.0)
        self.spec = ProfileErrorSpec(grade=cfg.grade, source=cfg.source)
        self._mode_groups = self._damping_groups()
        self._prepare_basis()
        self._masks()
        self.n_solves = 0
        self._gram_jit = jax.jit(self._gram)
        self._gram_vjp_jit = jax.jit(lambda ud, ct: jax.vjp(self._gram, ud)[1](ct)[0])
        self._loss_jit = jax.jit(self.loss)
        self._vg_jit = jax.jit(jax.value_and_grad(self.loss))

    def _set_targets(self, df, free):
        cfg, chans = self.cfg, self.channels
        self.table = df.reset_index(drop=True)
        self.speeds = tuple(sorted(set(float(s) for s in df["speed_rps"])))
        self.labels = tuple(sorted(set(df["load_label"])))
        self.points = (df[["speed_rps", "load_label"]].drop_duplicates().sort_values(["speed_rps", "load_label"])
                       .reset_index(drop=True))
        # targets: (n_points, n_channels), NaN where absent
        P, C = len(self.points), len(chans)
        tgt = np.full((P, C), np.nan)
        amp = np.full((P, C, len(cfg.orders)), np.nan)
        pidx = {(float(r.speed_rps), r.load_label): i for i, r in self.points.iterrows()}
        for _, r in df.iterrows():
            i, c = pidx[(float(r.speed_rps), r.load_label)], chans.index(r.channel)
            tgt[i, c] = math.log(r.rms_g)
            for o, k in enumerate(cfg.orders):
                amp[i, c, o] = math.log(r[f"amp_o{k:g}"])
        self.log_rms_target = tgt
        self.log_amp_target = amp
        self.point_speed_idx = np.array([self.speeds.index(float(s)) for s in self.points["speed_rps"]])
        self.point_label_idx = np.array([self.labels.index(lab) for lab in self.points["load_label"]])
        # fixed loads per point
        if "torque" in free:
            fixed = None
        elif "load_nm" in df.columns:
            lm = df.groupby(["speed_rps", "load_label"])["load_nm"].mean()
            fixed = np.array([lm[(float(r.speed_rps), r.load_label)] for _, r in self.points.iterrows()])
        else:
            tq = cfg.torques or {}
            missing = [lab for lab in self.labels if lab not in tq]
            if missing:
                raise ValueError(f"torques: no torque for load label {missing[0]!r} (give torques or free torque)")
            fixed = np.array([float(tq[lab]) for lab in self.points["load_label"]])
        self.fixed_load = fixed

    def with_measured(self, measured) -> "CalibrationProblem":
        """A copy with other measured targets at the same speeds, load labels and channels
        (reuses the compiled basis; for synthetic studies and resampling)."""
        import copy

        df = load_measured(measured, self.channels, self.cfg.orders)
        new = copy.copy(self)
        new._set_targets(df, tuple(self.cfg.free))
        if new.speeds != self.speeds or new.labels != self.labels:
            raise ValueError("with_measured: speeds and load labels must match the problem's")
        new._loss_jit = jax.jit(new.loss)
        new._vg_jit = jax.jit(jax.value_and_grad(new.loss))
        return new

    # ------------------------------------------------------------ parameters
    def _default_start(self, df):
        st = {}
        for n in self.names:
            g = _group(n)
            if g == "damping":
                st[n] = 0.05
            elif g == "torque":
                lab = n[len("torque_"):]
                tq = (self.cfg.torques or {}).get(lab)
                if tq is None and "load_nm" in df.columns:
                    tq = float(df.loc[df["load_label"] == lab, "load_nm"].mean())
                st[n] = float(tq) if tq is not None and tq > 0 else 10.0
            elif g == "noise":
                st[n] = 0.05
            else:
                st[n] = 1.0
        return st

    def _fixed_values(self):
        """Values of parameters that are not free (defaults)."""
        tq = self.cfg.torques or {}
        return {"damping": 0.05, "error_scale": 1.0, "f_Ha": 1.0, "f_f": 1.0, "random": 1.0, "gain": 1.0,
                **{f"torque_{k}": float(v) for k, v in tq.items()}}

    def to_u(self, x):
        x = np.asarray(x, float)
        a, b = np.log(self.lo), np.log(self.hi)
        p = (np.log(x) - a) / (b - a)
        return np.log(p) - np.log1p(-p)

    def to_x(self, u):
        a, b = jnp.log(jnp.asarray(self.lo)), jnp.log(jnp.asarray(self.hi))
        return jnp.exp(a + (b - a) * jax.nn.sigmoid(u))

    def _damp_idx(self):
        return [i for i, n in enumerate(self.names) if _group(n) == "damping"]

    def values(self, u):
        """dict name -> value (jnp), free ones from u, the rest fixed."""
        x = self.to_x(u)
        return {n: x[i] for i, n in enumerate(self.names)}

    # ------------------------------------------------------------ basis
    def _damping_groups(self):
        k = self.cfg.damping_groups
        f = self.sim.natural_frequencies_hz
        n = len(f)
        if k > n:
            raise ValueError(f"damping_groups = {k} is outside its valid range [1, {n}]")
        # modes sorted by frequency, split into k contiguous groups of equal count
        return np.array_split(np.arange(n), k)

    def zeta_vector(self, dvals):
        """(n_dof,) modal damping ratios (ordered as the system's modes) from the group values."""
        if len(dvals) == 1:
            return dvals[0]
        z = jnp.zeros(len(self.sim.natural_frequencies_hz))
        for g, v in zip(self._mode_groups, dvals):
            z = z.at[jnp.asarray(g)].set(v)
        return z

    def _prepare_basis(self):
        from ..dynamics.ode import PeriodicForce
        from ..mesh.deviations import draw_profile_errors
        from ..mesh.excitation import build_excitation

        sim, cfg = self.sim, self.cfg
        keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(cfg.seed), i))(jnp.arange(cfg.draws))
        quads = sim.quadratures()
        nb = self.nb
        # scale rows per basis: b0, b1 zero; then unit per term (or all terms)
        scl = np.zeros((nb, 3))
        if self._split_terms:
            scl[2], scl[3], scl[4] = (1, 0, 0), (0, 1, 0), (0, 0, 1)
        else:
            scl[2] = (1, 1, 1)
        self._basis_load = np.array([0.0, 1.0] + [0.0] * (nb - 2))
        excs = []
        for j, st in enumerate(sim.train.stages):
            errs = jax.vmap(lambda k: draw_profile_errors(jax.random.fold_in(k, j), st.geometry, self.spec))(keys)

            @jax.jit
            def tab(e, s, q=quads[j]):
                e = e.with_scales(f_Ha=s[0], f_f=s[1], random=s[2])
                exc = build_excitation(q, e)
                return exc if sim.n_per_mesh is None else PeriodicForce.from_excitation(exc, sim.n_per_mesh)

            # (draws, nb) -> flattened with basis fastest
            per = jax.vmap(lambda e: jax.vmap(lambda s: tab(e, s))(jnp.asarray(scl)))(errs)
            excs.append(per)
        S, D = len(self.speeds), cfg.draws
        flat = lambda a: jnp.broadcast_to(a[None], (S,) + a.shape).reshape((S * D * nb,) + a.shape[2:])
        self._exc = tuple(jax.tree_util.tree_map(flat, e) for e in excs)
        self._b_speed = jnp.repeat(jnp.asarray(self.speeds), D * nb)
        self._b_load = jnp.tile(jnp.asarray(self._basis_load), S * D)
        self.solves_per_basis = S * D * nb

    def _masks(self):
        n, fs = self.sim.n_out, self.sim.fs
        if self.cfg.band_hz is not None:
            lo, hi = self.cfg.band_hz
            if not (0 <= lo < hi):
                raise ValueError(f"band_hz = {self.cfg.band_hz} must satisfy 0 <= lo < hi")
        w = rfft_power_weights(n, fs, self.cfg.band_hz, dc=0.0)      # mean removed
        self._w = jnp.asarray(w / n ** 2)
        t = np.arange(n) / fs
        hann = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / n)
        E = np.zeros((len(self.speeds), n, max(1, len(self.cfg.orders))), complex)
        for i, s in enumerate(self.speeds):
            for o, k in enumerate(self.cfg.orders):
                E[i, :, o] = hann * np.exp(-2j * np.pi * k * s * t) * 2.0 / hann.sum()
        self._E = jnp.asarray(E)

    def _gram(self, ud):
        """Basis statistics for the damping part ud of u: G (S, D, C, nb, nb) (per-sample
        power Gram of the mean-removed basis) and P (S, D, C, nb, n_orders) (complex)."""
        from ..dynamics.etdrk4 import etd_matrices
        from ..dynamics.assembly import with_damping

        sim = self.sim
        a, b = jnp.log(jnp.asarray(self.lo[self._damp_idx()])), jnp.log(jnp.asarray(self.hi[self._damp_idx()]))
        dv = jnp.exp(a + (b - a) * jax.nn.sigmoid(ud)) if len(self._damp_idx()) else jnp.array([0.05])
        zeta = self.zeta_vector([dv[i] for i in range(dv.shape[0])])
        system = with_damping(sim.system, sim.train.rig, zeta)
        mats = etd_matrices(system, sim.h, sim.squarings)
        Y = jax.vmap(lambda s, l, e: sim._run(system, mats, s, l, e))(self._b_speed, self._b_load, self._exc)
        S, D, nb, C = len(self.speeds), self.cfg.draws, self.nb, len(self.channels)
        Y = Y.reshape(S, D, nb, C, -1)
        X = jnp.fft.rfft(Y, axis=-1)
        G = jnp.einsum("sdacf,sdbcf,f->sdcab", X, jnp.conj(X), self._w).real
        P = jnp.einsum("sdact,stO->sdcaO", Y.astype(jnp.complex128), self._E)
        return G, P

    def gram(self, ud):
        self.n_solves += self.solves_per_basis
        return self._gram_jit(jnp.asarray(ud))

    # ------------------------------------------------------------ head
    def _coeffs(self, v):
        """(n_points, nb) combination coefficients and (C,) gains."""
        P = len(self.points)
        if "torque" in self.cfg.free:
            tq = jnp.stack([v[f"torque_{lab}"] for lab in self.labels])
            L = tq[jnp.asarray(self.point_label_idx)]
        else:
            L = jnp.asarray(self.fixed_load)
        cols = [L]
        if self._split_terms:
            cols += [jnp.full(P, v.get(t, 1.0)) for t in ERROR_TERMS]
        else:
            cols.append(jnp.full(P, v.get("error_scale", 1.0)))
        # the basis responses are raw solves (b0: no load, no errors; b_k: one unit of
        # load or error term), each containing b0: y = b0 + sum_k c_k (b_k - b0)
        c0 = 1.0 - sum(cols)
        c = jnp.stack([c0] + cols, axis=1)
        g = jnp.stack([v.get(f"gain_{ch}", 1.0) for ch in self.channels])
        return c, g

    def _noise(self, v):
        """(C,) additive RMS floor per channel [g] (0 unless "noise" is free)."""
        return jnp.stack([jnp.asarray(v.get(f"noise_{ch}", 0.0)) for ch in self.channels])

    def predictions(self, u, G, P):
        """log RMS (n_points, C) and log order amplitudes (n_points, C, n_orders)."""
        v = self.values(u)
        c, g = self._coeffs(v)
        si = jnp.asarray(self.point_speed_idx)
        Gp = G[si]                                       # (Pn, D, C, nb, nb)
        pw = jnp.einsum("pa,pdcab,pb->pdc", c, Gp, c).mean(axis=1)
        log_rms = 0.5 * jnp.log(g[None] ** 2 * pw + self._noise(v)[None] ** 2)
        if not self.cfg.orders:
            return log_rms, jnp.zeros(log_rms.shape + (0,))
        Pp = P[si]                                       # (Pn, D, C, nb, O)
        amp2 = jnp.abs(jnp.einsum("pa,pdcaO->pdcO", c.astype(jnp.complex128), Pp)) ** 2
        log_amp = 0.5 * jnp.log(amp2.mean(axis=1) + 1e-300) + jnp.log(g)[None, :, None]
        return log_rms, log_amp

    def residuals_from(self, u, G, P):
        lr, la = self.predictions(u, G, P)
        t = jnp.asarray(self.log_rms_target)
        m = np.isfinite(self.log_rms_target)
        r = [(lr - jnp.nan_to_num(t))[m]]
        if self.cfg.orders:
            ta = jnp.asarray(self.log_amp_target)
            ma = np.isfinite(self.log_amp_target)
            r.append(math.sqrt(self.cfg.order_weight) * (la - jnp.nan_to_num(ta))[ma]
                     * math.sqrt(m.sum() / max(1, ma.sum())))
        return jnp.concatenate(r)

    def _n_rms(self):
        return int(np.isfinite(self.log_rms_target).sum())

    def loss_from(self, u, G, P):
        r = self.residuals_from(u, G, P)
        return jnp.sum(r ** 2) / self._n_rms()

    def loss(self, u):
        """Mean squared log-RMS residual (+ weighted order term): pure in u (runs the solves)."""
        u = jnp.asarray(u)
        ud = u[jnp.asarray(self._damp_idx(), dtype=int)] if self._damp_idx() else jnp.zeros(0)
        G, P = self._gram(ud)
        return self.loss_from(u, G, P)

    def residuals(self, u):
        u = jnp.asarray(u)
        ud = u[jnp.asarray(self._damp_idx(), dtype=int)] if self._damp_idx() else jnp.zeros(0)
        G, P = self.gram(ud)
        return self.residuals_from(u, G, P)

    def value_and_grad(self, u):
        self.n_solves += 2 * self.solves_per_basis
        return self._vg_jit(jnp.asarray(u))


# ============================================================== result
@dataclasses.dataclass
class CalibrationResult:
    names: list
    values: dict
    std_errors: dict
    loss: float
    loss_history: list
    residuals: pd.DataFrame
    n_solves: int
    wall_s: float
    iterations: int
    converged: bool
    hessian_condition: float
    gn_hessian_log: np.ndarray
    covariance: Optional[np.ndarray]
    config: CalibrationConfig
    metrics: dict

    def to_dict(self) -> dict:
        cfg = self.config
        v = self.values
        chans = list(dict.fromkeys(self.residuals["channel"]))
        labels = list(dict.fromkeys(self.residuals["load_label"]))
        tq = {}
        for lab in labels:
            if f"torque_{lab}" in v:
                tq[lab] = v[f"torque_{lab}"]
            else:
                tq[lab] = float(self.residuals.loc[self.residuals["load_label"] == lab, "load_nm"].mean())
        damp = [v[n] for n in self.names if _group(n) == "damping"] or [0.05]
        return {
            "gearjax_version": __version__, "preset": cfg.preset, "grade": cfg.grade, "source": cfg.source,
            "fs_hz": cfg.fs_hz, "duration_s": cfg.duration_s, "settle_s": cfg.settle_s,
            "max_step_us": cfg.max_step_us, "draws": cfg.draws, "seed": cfg.seed, "band_hz": cfg.band_hz,
            "orders": list(cfg.orders), "free": list(cfg.free), "method": cfg.method,
            "damping": damp[0] if len(damp) == 1 else damp, "damping_groups": cfg.damping_groups,
            "error_scales": {t: v.get(t, v.get("error_scale", 1.0)) for t in ERROR_TERMS},
            "gain": {c: v.get(f"gain_{c}", 1.0) for c in chans},
            "noise_g": {c: v.get(f"noise_{c}", 0.0) for c in chans},
            "torque_nm_per_label": tq,
            "values": v, "std_errors": self.std_errors,
            "loss": self.loss, "loss_history": self.loss_history, "iterations": self.iterations,
            "converged": self.converged, "n_solves": self.n_solves, "wall_s": self.wall_s,
            "hessian_condition": self.hessian_condition, "metrics": self.metrics,
            "points": self.residuals.to_dict(orient="records"),
        }

    def save(self, path) -> None:
        Path(path).write_text(json.dumps(_jsonable(self.to_dict()), indent=2))


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, (np.generic, jax.Array)):
        o = np.asarray(o).item() if np.ndim(o) == 0 else np.asarray(o).tolist()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


# ============================================================== optimisers
def _progress(enabled, total):
    if not enabled:
        return None
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    p = Progress(TextColumn("calibrate"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                 TextColumn("loss {task.fields[loss]:.4e}"), TimeElapsedColumn(), transient=True)
    p.start()
    p.add_task("fit", total=total, loss=float("nan"))
    return p


def _run_joint(prob: CalibrationProblem, u, cfg, history):
    import optax

    if cfg.method == "adam":
        opt = optax.adam(cfg.learning_rate)
    else:
        opt = optax.lbfgs()
    state = opt.init(u)
    best, best_u, stall, it, conv = np.inf, u, 0, 0, False
    bar = _progress(cfg.progress, cfg.max_iter)
    try:
        for it in range(1, cfg.max_iter + 1):
            val, g = prob.value_and_grad(u)
            val = float(val)
            history.append(val)
            if val < best * (1 - cfg.tol) - 1e-15:
                best, best_u, stall = val, u, 0
            else:
                stall += 1
            if bar:
                bar.update(bar.task_ids[0], completed=it, loss=val)
            if stall >= cfg.patience or float(jnp.max(jnp.abs(g))) < 1e-10:
                conv = True
                break
            if cfg.method == "adam":
                upd, state = opt.update(g, state, u)
            else:
                upd, state = opt.update(g, state, u, value=val, grad=g, value_fn=prob._loss_jit)
                prob.n_solves += prob.solves_per_basis * 2       # line-search evaluations (approx.)
            u = optax.apply_updates(u, upd)
    finally:
        if bar:
            bar.stop()
    return best_u, it, conv


def _make_inner(prob, free_idx, iters=100):
    """Jitted optax.lbfgs on the non-damping parameters for fixed basis statistics:
    (u_full, G, P) -> (u_opt, loss, dloss/dG, dloss/dP, dloss/du)."""
    import optax

    fi = jnp.asarray(free_idx, dtype=int)
    opt = optax.lbfgs()

    @jax.jit
    def run(u_full, G, P):
        f = lambda w: prob.loss_from(u_full.at[fi].set(w), G, P)
        vg = optax.value_and_grad_from_state(f)

        def step(carry, _):
            w, s = carry
            val, g = vg(w, state=s)
            upd, s = opt.update(g, s, w, value=val, grad=g, value_fn=f)
            return (optax.apply_updates(w, upd), s), val

        if len(free_idx):
            (w, _), _ = jax.lax.scan(step, (u_full[fi], opt.init(u_full[fi])), None, length=iters)
            uf = u_full.at[fi].set(w)
        else:
            uf = u_full
        val, (gG, gP, gu) = _vg3(prob, uf, G, P)
        return uf, val, gG, gP, gu

    return run


def _vg3(prob, u, G, P):
    val, (gu, gG, gP) = jax.value_and_grad(prob.loss_from, argnums=(0, 1, 2))(u, G, P)
    return val, (gG, gP, gu)


def _run_profile(prob: CalibrationProblem, u, cfg, history):
    """Variable projection: outer over damping, inner (no solves) over the rest."""
    di = prob._damp_idx()
    oi = [i for i in range(len(prob.names)) if i not in di]
    if not di:
        G, P = prob.gram(jnp.zeros(0))
        u, val, *_ = _make_inner(prob, oi)(u, G, P)
        history.append(float(val))
        return u, 1, True
    cache = {}
    inner = _make_inner(prob, oi)
    dia = jnp.asarray(di)

    def profiled(ud):
        key = tuple(np.round(np.asarray(ud), 12))
        if key in cache:
            return cache[key]
        G, P = prob.gram(ud)
        uf, val, gG, gP, gu = inner(u_cur[0].at[dia].set(ud), G, P)
        # envelope theorem: d/dud at the inner optimum = partial derivative (through G, P)
        gd = prob._gram_vjp_jit(jnp.asarray(ud), (gG, gP)) + gu[dia]
        prob.n_solves += prob.solves_per_basis
        u_cur[0] = uf
        cache[key] = (float(val), gd, uf)
        return cache[key]

    u_cur = [u]
    ud = u[jnp.asarray(di)]
    # outer: 1-D (or few-D) quasi-Newton with backtracking, on the profiled loss
    bar = _progress(cfg.progress, cfg.max_iter)
    best, it, conv = np.inf, 0, False
    val, g, uf = profiled(ud)
    history.append(val)
    Hinv = jnp.eye(len(di)) * min(1.0, 0.3 / max(float(jnp.max(jnp.abs(g))), 1e-12))
    try:
        for it in range(1, cfg.max_iter + 1):
            step = -Hinv @ g
            step = jnp.clip(step, -1.0, 1.0)
            t = 1.0
            for _ in range(8):
                v2, g2, uf2 = profiled(ud + t * step)
                if v2 <= val + 1e-4 * t * float(g @ step):
                    break
                t *= 0.5
            s, yv = t * step, g2 - g
            if float(s @ yv) > 1e-16:            # BFGS update
                rho = 1.0 / float(s @ yv)
                I = jnp.eye(len(di))
                Hinv = (I - rho * jnp.outer(s, yv)) @ Hinv @ (I - rho * jnp.outer(yv, s)) + rho * jnp.outer(s, s)
            rel = (val - v2) / max(abs(val), 1e-300)
            if v2 < val:
                ud, val, g, uf = ud + s, v2, g2, uf2
            history.append(val)
            if bar:
                bar.update(bar.task_ids[0], completed=it, loss=val)
            if (0 <= rel < cfg.tol * 1e3 and it > 1) or float(jnp.max(jnp.abs(g))) < 1e-7 or v2 >= val and t < 0.01:
                conv = True
                break
    finally:
        if bar:
            bar.stop()
    return uf, it, conv


# ============================================================== uncertainty
def _gauss_newton(prob: CalibrationProblem, u):
    """Jacobian of residuals w.r.t. log-parameters (AD, damping by central differences
    of the basis), covariance of the parameters and the condition of J^T J."""
    names = prob.names
    x = np.asarray(prob.to_x(u))
    di = prob._damp_idx()
    ud0 = u[jnp.asarray(di, dtype=int)] if di else jnp.zeros(0)
    G, P = prob.gram(ud0)

    def r_of_logx(lx, G_, P_):
        return prob.residuals_from(jnp.asarray(prob.to_u_jnp(jnp.exp(lx))), G_, P_)

    lx = jnp.log(jnp.asarray(x))
    J = np.array(jax.jacfwd(lambda l: r_of_logx(l, G, P))(lx))       # head part (G fixed)
    # damping columns: central differences in log-damping (through the basis)
    h = 1e-3
    for k, i in enumerate(di):
        cols = []
        for sgn in (1, -1):
            lxp = lx.at[i].add(sgn * h)
            up = jnp.asarray(prob.to_u_jnp(jnp.exp(lxp)))
            Gp, Pp = prob.gram(up[jnp.asarray(di)])
            cols.append(np.asarray(prob.residuals_from(up, Gp, Pp)))
        J[:, i] = (cols[0] - cols[1]) / (2 * h)
    r = np.asarray(prob.residuals_from(u, G, P))
    N, p = J.shape
    H = J.T @ J
    if not np.all(np.isfinite(H)):
        return J, H, float("inf"), None, {n: float("nan") for n in names}, r
    ev = np.linalg.eigvalsh(H)
    cond = float(ev[-1] / max(ev[0], 1e-300))
    cov_log = None
    se = {n: float("nan") for n in names}
    cov = None
    if N > p and ev[0] > 1e-14 * ev[-1]:
        s2 = float(r @ r) / (N - p)
        cov_log = s2 * np.linalg.inv(H)
        cov = cov_log * np.outer(x, x)                                  # delta method
        se = {n: float(x[i] * math.sqrt(cov_log[i, i])) for i, n in enumerate(names)}
    return J, H, cond, cov, se, r


def _to_u_jnp(self, x):
    a, b = jnp.log(jnp.asarray(self.lo)), jnp.log(jnp.asarray(self.hi))
    p = (jnp.log(x) - a) / (b - a)
    return jnp.log(p) - jnp.log1p(-p)


CalibrationProblem.to_u_jnp = _to_u_jnp


# ============================================================== driver
def calibrate(measured, config: CalibrationConfig = CalibrationConfig(), problem: Optional[CalibrationProblem] = None
              ) -> CalibrationResult:
    """Fit the free parameters of `config` to the measured table (path or DataFrame)."""
    t0 = time.perf_counter()
    prob = problem if problem is not None else CalibrationProblem(measured, config)
    cfg = prob.cfg
    prob.n_solves = 0
    history: list = []
    u = jnp.asarray(prob.u0)
    if cfg.method == "profile":
        u, it, conv = _run_profile(prob, u, cfg, history)
    else:
        u, it, conv = _run_joint(prob, u, cfg, history)
    J, H, cond, cov, se, r = _gauss_newton(prob, u)
    x = np.asarray(prob.to_x(u))
    values = {n: float(x[i]) for i, n in enumerate(prob.names)}
    di = prob._damp_idx()
    G, P = prob.gram(u[jnp.asarray(di, dtype=int)] if di else jnp.zeros(0))
    lr, _ = prob.predictions(u, G, P)
    lr = np.asarray(lr)
    v = prob.values(u)
    c, _ = prob._coeffs(v)
    rows = []
    for i, pt in prob.points.iterrows():
        for ci, ch in enumerate(prob.channels):
            if not np.isfinite(prob.log_rms_target[i, ci]):
                continue
            rows.append({"speed_rps": float(pt.speed_rps), "load_label": pt.load_label,
                         "load_nm": float(c[i, 1]), "channel": ch,
                         "measured_rms_g": float(math.exp(prob.log_rms_target[i, ci])),
                         "fitted_rms_g": float(math.exp(lr[i, ci])),
                         "log_residual": float(lr[i, ci] - prob.log_rms_target[i, ci])})
    res = pd.DataFrame(rows)
    lres = res["log_residual"].to_numpy()
    metrics = {"mean_abs_log_error": float(np.mean(np.abs(lres))), "rms_log_error": float(np.sqrt(np.mean(lres ** 2))),
               "max_abs_log_error": float(np.max(np.abs(lres))), "n_points": int(len(res)),
               "n_parameters": len(prob.names)}
    return CalibrationResult(names=list(prob.names), values=values, std_errors=se, loss=float(np.sum(r ** 2) / prob._n_rms()),
                             loss_history=history, residuals=res, n_solves=prob.n_solves,
                             wall_s=time.perf_counter() - t0, iterations=it, converged=conv,
                             hessian_condition=cond, gn_hessian_log=H, covariance=cov, config=cfg, metrics=metrics)


# ============================================================== prediction
@functools.lru_cache(maxsize=8)
def _cached_sim(preset, fs, duration, settle, max_step_us, channels):
    from ..dynamics.simulate import Simulator
    from ..presets import get_train

    return Simulator(get_train(preset), fs_hz=fs, duration_s=duration, settle_s=settle, max_step_us=max_step_us,
                     channels=channels, phase="nominal")


@functools.lru_cache(maxsize=32)
def _cached_exc(sim_key, grade, source, scales, draws, seed):
    from ..mesh.deviations import ProfileErrorSpec

    sim = _cached_sim(*sim_key)
    spec = ProfileErrorSpec(grade=grade, source=source, scale_f_Ha=scales[0], scale_f_f=scales[1],
                            scale_random=scales[2])
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(seed), i))(jnp.arange(draws))
    return sim.draw_excitations(keys, spec)


def _load_fit(fit):
    if isinstance(fit, dict):
        return fit
    p = Path(fit)
    if not p.is_file():
        raise FileNotFoundError(f"fit file not found: {p}")
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"fit file {p} is not valid JSON: {e}") from None


def predict_rms(fit, preset: Optional[str] = None, speed_rps: float = 40.0, load_nm: Optional[float] = None,
                load_label: Optional[str] = None, draws: int = 4, seed: int = 0) -> dict:
    """RMS [g] per channel of the calibrated model (fit: JSON path or dict) at one
    operating point; the load is load_nm [N m] or the fitted torque of load_label."""
    from ..dynamics.assembly import with_damping
    from ..dynamics.etdrk4 import etd_matrices

    f = _load_fit(fit)
    for k in ("preset", "fs_hz", "duration_s", "gain", "damping", "error_scales"):
        if k not in f:
            raise ValueError(f"fit: missing key {k!r}")
    preset = f["preset"] if preset is None else preset
    if preset != f["preset"]:
        raise ValueError(f"preset = {preset!r} does not match the fit's preset {f['preset']!r}")
    if not (isinstance(speed_rps, (int, float)) and math.isfinite(speed_rps) and speed_rps > 0):
        raise ValueError(f"speed_rps = {speed_rps!r} is outside its valid range (0, inf)")
    if load_nm is None:
        tq = f.get("torque_nm_per_label", {})
        if load_label is None:
            raise ValueError("load: give load_nm or load_label")
        if load_label not in tq:
            raise ValueError(f"load_label = {load_label!r} is unknown; valid: {', '.join(tq)}")
        load_nm = float(tq[load_label])
    if not (math.isfinite(load_nm) and load_nm >= 0):
        raise ValueError(f"load_nm = {load_nm!r} is outside its valid range [0, inf)")
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise ValueError(f"draws = {draws!r} is outside its valid range [1, inf)")
    chans = tuple(f["gain"])
    key = (preset, float(f["fs_hz"]), float(f["duration_s"]), float(f.get("settle_s", 0.05)),
           float(f.get("max_step_us", 10.0)), chans)
    sim = _cached_sim(*key)
    sim.check_operating_point(float(speed_rps), float(load_nm))
    es = f["error_scales"]
    exc = _cached_exc(key, int(f.get("grade", 7)), f.get("source", "bgu"),
                      (float(es["f_Ha"]), float(es["f_f"]), float(es["random"])), draws, seed)
    z = f["damping"]
    zeta = _zeta_for(sim, z, int(f.get("damping_groups", 1)))
    system, mats = _cached_system(key, zeta)
    y = sim._run_batch_jit(system, mats, jnp.full(draws, float(speed_rps)), jnp.full(draws, float(load_nm)), exc)
    y = np.asarray(y)
    band = f.get("band_hz")
    out = {}
    for i, ch in enumerate(chans):
        yi = y[:, i, :] - y[:, i, :].mean(-1, keepdims=True)
        if band:
            from ..signals import rms as _rms
            p = np.mean([_rms(v, sim.fs, tuple(band)) ** 2 for v in yi])
        else:
            p = float(np.mean(yi ** 2))
        noise = float(f.get("noise_g", {}).get(ch, 0.0))
        out[ch] = math.sqrt(float(f["gain"][ch]) ** 2 * p + noise ** 2)
    return out


def _zeta_for(sim, z, groups):
    if groups == 1 or not isinstance(z, (list, tuple)):
        return float(z if not isinstance(z, (list, tuple)) else z[0])
    n = len(sim.natural_frequencies_hz)
    v = np.zeros(n)
    for g, val in zip(np.array_split(np.arange(n), groups), z):
        v[g] = val
    return tuple(v)


_SYS_CACHE: dict = {}


def _cached_system(key, zeta):
    from ..dynamics.etdrk4 import etd_matrices
    from ..dynamics.assembly import with_damping

    k = (key, zeta)
    if k not in _SYS_CACHE:
        sim = _cached_sim(*key)
        system = with_damping(sim.system, sim.train.rig, jnp.asarray(zeta))
        _SYS_CACHE[k] = (system, etd_matrices(system, sim.h, sim.squarings))
    return _SYS_CACHE[k]
