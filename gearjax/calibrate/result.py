"""`CalibrationResult`, the fit JSON (write and read) and the fitted values per point.

Fit JSON keys: preset, grade, source, fs_hz, duration_s, settle_s, max_step_us,
oversample, geometry (overrides on every stage; {} = the preset's), hold_torques, draws,
seed, band_hz, orders, rms_without_orders (orders whose lines the fitted RMS leaves out: a
diagnostic fit's; the points' RMS are then those, `calibrated_model` still simulates the
whole signal; absent in fits before it: none), free, method; the model: damping_frame ("elastic" or "absolute";
fits without the key were made before it existed, with "absolute" damping: the only
frame then, `LEGACY_DAMPING_FRAME`), damping (a number, or one per group with
damping_groups), error_scales {f_Ha, f_f, random}, gain / noise_g {channel: value},
torque_nm_per_label {label: N m}, path {channel: {freq_hz, zeta, gain}} (the fitted
transmission-path resonance per channel; {} without one); the fit: values, std_errors,
loss, loss_history, iterations, converged, n_solves, wall_s, hessian_condition (of the
parameters not on a bound), on_bound (the parameters that ended on a bound: held, no
standard error), metrics and points (one per (speed, load label, channel):
measured_rms_g, fitted_rms_g, log_residual).
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Optional, Union

import jax
import numpy as np
import pandas as pd

from .. import __version__
from .._io import write_json
from .config import CalibrationConfig, check_geometry, train_for
from .parameters import ERROR_TERMS, FIXED_VALUES, group_of

__all__ = ["CalibrationResult", "jsonable", "load_fit", "fit_points", "fit_metrics", "REQUIRED_KEYS",
           "LEGACY_DAMPING_FRAME"]

REQUIRED_KEYS = ("preset", "fs_hz", "duration_s", "gain", "damping", "error_scales")
LEGACY_DAMPING_FRAME = "absolute"


def jsonable(o):
    """o with numpy / JAX values as Python numbers and lists, non-finite floats as None."""
    if isinstance(o, dict):
        return {str(k): jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [jsonable(v) for v in o]
    if isinstance(o, (np.generic, np.ndarray, jax.Array)):
        o = np.asarray(o).item() if np.ndim(o) == 0 else np.asarray(o).tolist()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def load_fit(fit: Union[str, Path, dict]) -> dict:
    """A fit (JSON path or dict) with its required keys checked."""
    if isinstance(fit, (str, Path)):
        p = Path(fit)
        if not p.is_file():
            raise FileNotFoundError(f"fit file not found: {p}")
        try:
            fit = json.loads(p.read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"fit file {p} is not valid JSON: {e}") from None
    if not isinstance(fit, dict):
        raise ValueError(f"fit must be a JSON path, a dict or a CalibrationResult, got {type(fit).__name__}")
    missing = [k for k in REQUIRED_KEYS if k not in fit]
    if missing:
        raise ValueError(f"fit: missing key {missing[0]!r}")
    return fit


def fit_points(prob, u, loads) -> pd.DataFrame:
    """One row per present target: speed_rps, load_label, load_nm, channel, measured and
    fitted RMS [g] and the log residual. loads: (P,) brake torque per point [N m]."""
    lr = np.asarray(prob.objective.predictions(u, prob.gram(u))[0])
    t = prob.targets
    rows = []
    for i, pt in t.points.iterrows():
        for ci, ch in enumerate(t.channels):
            if np.isfinite(t.log_rms[i, ci]):
                rows.append({"speed_rps": float(pt.speed_rps), "load_label": pt.load_label,
                             "load_nm": float(loads[i]), "channel": ch,
                             "measured_rms_g": math.exp(t.log_rms[i, ci]), "fitted_rms_g": math.exp(lr[i, ci]),
                             "log_residual": float(lr[i, ci] - t.log_rms[i, ci])})
    return pd.DataFrame(rows)


def fit_metrics(points: pd.DataFrame, n_parameters: int) -> dict:
    lres = points["log_residual"].to_numpy()
    return {"mean_abs_log_error": float(np.mean(np.abs(lres))), "rms_log_error": float(np.sqrt(np.mean(lres ** 2))),
            "max_abs_log_error": float(np.max(np.abs(lres))), "n_points": int(len(points)),
            "n_parameters": n_parameters}


@dataclasses.dataclass
class CalibrationResult:
    """The fitted values (`values`, name -> value), their Gauss-Newton standard errors,
    the loss and its history, the fitted points (`residuals`), bookkeeping and the config."""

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
    damping_frame: Optional[str] = None       # the frame used (None: the config's, else the preset's)
    on_bound: list = dataclasses.field(default_factory=list)   # parameters that ended on a bound (held)

    def _torques(self) -> dict:
        tq = {}
        for lab in dict.fromkeys(self.residuals["load_label"]):
            tq[lab] = self.values.get(f"torque_{lab}",
                                      float(self.residuals.loc[self.residuals["load_label"] == lab, "load_nm"].mean()))
        return tq

    def to_dict(self) -> dict:
        """The fit JSON (module doc), JSON-ready."""
        cfg, v = self.config, self.values
        chans = list(dict.fromkeys(self.residuals["channel"]))
        damp = [v[n] for n in self.names if group_of(n) == "damping"] or [FIXED_VALUES["damping"]]
        return jsonable({
            "gearjax_version": __version__, "preset": cfg.preset, "grade": cfg.grade, "source": cfg.source,
            "fs_hz": cfg.fs_hz, "duration_s": cfg.duration_s, "settle_s": cfg.settle_s,
            "max_step_us": cfg.max_step_us, "oversample": cfg.oversample, "geometry": check_geometry(cfg.geometry),
            "hold_torques": list(cfg.hold_torques), "draws": cfg.draws, "seed": cfg.seed, "band_hz": cfg.band_hz,
            "orders": list(cfg.orders), "order_weight": cfg.order_weight,
            "rms_without_orders": list(cfg.rms_without_orders), "free": list(cfg.free),
            "method": cfg.method,
            "damping_frame": self.damping_frame or train_for(cfg.preset, cfg.damping_frame,
                                                             cfg.geometry).rig.damping_frame,
            "damping": damp[0] if len(damp) == 1 else damp, "damping_groups": cfg.damping_groups,
            "error_scales": {t: v.get(t, v.get("error_scale", 1.0)) for t in ERROR_TERMS},
            "gain": {c: v.get(f"gain_{c}", FIXED_VALUES["gain"]) for c in chans},
            "noise_g": {c: v.get(f"noise_{c}", FIXED_VALUES["noise"]) for c in chans},
            "torque_nm_per_label": self._torques(),
            "path": {c: {"freq_hz": v[f"path_hz_{c}"], "zeta": v[f"path_zeta_{c}"], "gain": v[f"path_gain_{c}"]}
                     for c in chans if f"path_hz_{c}" in v},
            "values": v, "std_errors": self.std_errors, "on_bound": self.on_bound,
            "loss": self.loss, "loss_history": self.loss_history, "iterations": self.iterations,
            "converged": self.converged, "n_solves": self.n_solves, "wall_s": self.wall_s,
            "hessian_condition": self.hessian_condition, "metrics": self.metrics,
            "points": self.residuals.to_dict(orient="records"),
        })

    def save(self, path, extra: Optional[dict] = None) -> Path:
        """Write the fit JSON (plus `extra` keys) atomically."""
        return write_json(path, jsonable({**self.to_dict(), **(extra or {})}))

