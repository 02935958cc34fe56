"""Gauss-Newton uncertainty at the optimum (Seber & Wild, Nonlinear Regression, Wiley
1989, Sec. 2.1 and 5.1).

J = d residuals / d log-parameters: automatic differentiation (forward mode) for all
parameters but damping, whose columns are central differences through the basis (the
checkpointed integration loop is differentiable in reverse mode only). A parameter that
ends on one of its bounds (within `ON_BOUND` = 1e-3 of its log-range) is an active
constraint: it is held there, and the covariance is that of the others (the active-set
view of bound-constrained least squares; its own standard error is undefined, NaN, and it
is listed in `on_bound`). The covariance is
s^2 (J_f^T J_f)^-1 in log-parameters, J_f the columns of the interior parameters, with
s^2 = SSR / (N - p_f) (none when N <= p_f or J_f^T J_f is singular), mapped to the
parameters by the delta method; the condition number of J_f^T J_f in log-parameters is
scale free: > 1e8 flags a combination the data do not determine. `hessian_log` is the
J^T J of all parameters (its eigenvectors: the combinations the data determine).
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
    condition: float                  # of J_f^T J_f (the interior parameters)
    covariance: Optional[np.ndarray]  # (p, p) of the parameters (zero rows / columns on bounds), or None
    std_errors: dict
    residuals: np.ndarray             # (N,)
    on_bound: tuple = ()              # names of the parameters on a bound (held)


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
    """Jacobian, J^T J, the condition, the covariance and standard errors at u (module doc)."""
    names = prob.names
    x = np.asarray(prob.to_x(u))
    J, r = _jacobian(prob, u)
    H = J.T @ J
    bound = prob.params.on_bounds(x)
    held = tuple(n for n, b in zip(names, bound) if b)
    nan = {n: float("nan") for n in names}
    f = np.flatnonzero(~bound)
    Hf = H[np.ix_(f, f)]
    if not np.all(np.isfinite(H)) or f.size == 0:
        return GaussNewton(J, H, float("inf"), None, nan, r, held)
    ev = np.linalg.eigvalsh(Hf)
    cond = float(ev[-1] / max(ev[0], 1e-300))
    N = J.shape[0]
    if N <= f.size or ev[0] <= 1e-14 * ev[-1]:
        return GaussNewton(J, H, cond, None, nan, r, held)
    cov_log = np.zeros_like(H)
    cov_log[np.ix_(f, f)] = float(r @ r) / (N - f.size) * np.linalg.inv(Hf)
    se = {n: float(x[i] * math.sqrt(cov_log[i, i])) if not bound[i] else float("nan") for i, n in enumerate(names)}
    return GaussNewton(J, H, cond, cov_log * np.outer(x, x), se, r, held)
