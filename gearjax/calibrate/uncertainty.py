"""Gauss-Newton uncertainty at the optimum (Seber & Wild, Nonlinear Regression, Wiley
1989, Sec. 2.1 and 5.1).

J = d residuals / d log-parameters: automatic differentiation (forward mode) for all
parameters but damping, whose columns are central differences through the basis (the
checkpointed integration loop is differentiable in reverse mode only). The covariance is
s^2 (J^T J)^-1 in log-parameters with s^2 = SSR / (N - p) (none when N <= p or J^T J is
singular), mapped to the parameters by the delta method; the condition number of J^T J
in log-parameters is scale free: > 1e8 flags a combination the data do not determine.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from .problem import CalibrationProblem

__all__ = ["GaussNewton", "gauss_newton"]

_LOG_STEP = 1e-3        # central-difference step in log-damping


@dataclasses.dataclass(frozen=True)
class GaussNewton:
    jacobian: np.ndarray              # (N, p) d residuals / d log-parameters
    hessian_log: np.ndarray           # (p, p) J^T J
    condition: float
    covariance: Optional[np.ndarray]  # (p, p) of the parameters, or None
    std_errors: dict
    residuals: np.ndarray             # (N,)


def _jacobian(prob: CalibrationProblem, u) -> tuple:
    """(J, residuals) at u."""
    par, obj = prob.params, prob.objective
    lx = jnp.log(par.to_x(u))
    st = prob.gram(u)
    J = np.array(jax.jacfwd(lambda l: obj.residuals_x(jnp.exp(l), st))(lx))
    r0 = np.asarray(obj.residuals(u, st))
    for i in par.index("damping"):
        # central differences, one-sided where a step would leave the bounds (a fit on its bound)
        lo, hi = math.log(par.lo[i]), math.log(par.hi[i])
        steps = [d for d in (_LOG_STEP, -_LOG_STEP) if lo < float(lx[i]) + d < hi]
        cols = {}
        for d in steps:
            up = par.to_u(jnp.exp(lx.at[i].add(d)))
            cols[d] = np.asarray(obj.residuals(up, prob.gram(up)))
        if len(cols) == 2:
            J[:, i] = (cols[_LOG_STEP] - cols[-_LOG_STEP]) / (2 * _LOG_STEP)
        else:
            (d, c), = cols.items()
            J[:, i] = (c - r0) / d
    return J, r0


def gauss_newton(prob: CalibrationProblem, u) -> GaussNewton:
    """Jacobian, J^T J, its condition, the covariance and standard errors at u."""
    names = prob.names
    x = np.asarray(prob.to_x(u))
    J, r = _jacobian(prob, u)
    H = J.T @ J
    nan = {n: float("nan") for n in names}
    if not np.all(np.isfinite(H)):
        return GaussNewton(J, H, float("inf"), None, nan, r)
    ev = np.linalg.eigvalsh(H)
    cond = float(ev[-1] / max(ev[0], 1e-300))
    N, p = J.shape
    if N <= p or ev[0] <= 1e-14 * ev[-1]:
        return GaussNewton(J, H, cond, None, nan, r)
    cov_log = float(r @ r) / (N - p) * np.linalg.inv(H)
    se = {n: float(x[i] * math.sqrt(cov_log[i, i])) for i, n in enumerate(names)}
    return GaussNewton(J, H, cond, cov_log * np.outer(x, x), se, r)
