"""`calibrate`: fit the free parameters of a configuration to a measured table."""
from __future__ import annotations

import time
from typing import Optional

import jax.numpy as jnp
import numpy as np

from .config import CalibrationConfig
from .optimise import run_joint, run_profile
from .problem import CalibrationProblem
from .result import CalibrationResult, fit_metrics, fit_points
from .uncertainty import gauss_newton

__all__ = ["calibrate"]


def calibrate(measured, config: CalibrationConfig = CalibrationConfig(),
              problem: Optional[CalibrationProblem] = None, u0=None, starts=None) -> CalibrationResult:
    """Fit the free parameters of `config` to the measured table (path or DataFrame), or
    of a prepared `problem` (its config and targets; `measured` is then not read); u0:
    the unconstrained start (order `problem.names`; default the config's start), e.g. the
    best point of `scan_geometry`. starts (method "profile"): dicts of parameter values
    (name -> value) replacing those of u0; at the damping where the descent ends the
    inner fit is restarted from each, and the descent resumes from a lower optimum
    (`optimise.run_profile`; no solves: for a multimodal parameter such as a path's
    resonance frequency)."""
    t0 = time.perf_counter()
    method = (problem.config if problem is not None else config).method
    if starts and method != "profile":
        raise ValueError(f"starts: only method = 'profile' restarts its inner fit; method is {method!r}")
    prob = problem if problem is not None else CalibrationProblem(measured, config)
    cfg = prob.config
    prob.n_solves = 0
    history: list = []
    if u0 is not None and np.shape(u0) != (len(prob.names),):
        raise ValueError(f"u0 has shape {np.shape(u0)}, expected ({len(prob.names)},) (one per free parameter)")
    u = jnp.asarray(prob.u0 if u0 is None else u0, jnp.float64)
    if cfg.method == "profile":
        us = prob.start_points(u, starts) if starts else ()
        u, it, conv = run_profile(prob, u, history, us)
    else:
        u, it, conv = run_joint(prob, u, history)
    gn = gauss_newton(prob, u)
    x = np.asarray(prob.to_x(u))
    c, _ = prob.objective.coefficients(prob.params.values(u))
    points = fit_points(prob, u, np.asarray(c[:, 1]))
    r = gn.residuals
    return CalibrationResult(names=list(prob.names), values={n: float(x[i]) for i, n in enumerate(prob.names)},
                             std_errors=gn.std_errors, loss=float(np.sum(r ** 2) / prob.objective.n_rms),
                             loss_history=history, residuals=points, n_solves=prob.n_solves,
                             wall_s=time.perf_counter() - t0, iterations=it, converged=conv,
                             hessian_condition=gn.condition, gn_hessian_log=gn.hessian_log,
                             covariance=gn.covariance, config=cfg, metrics=fit_metrics(points, len(prob.names)),
                             damping_frame=prob.damping_frame, on_bound=list(gn.on_bound))
