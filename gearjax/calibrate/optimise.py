"""Optimisers of the calibration loss (early stopping on the relative loss decrease).

- "adam": optax.adam on all parameters jointly (Kingma & Ba, ICLR 2015);
- "lbfgs": optax.lbfgs jointly (Nocedal & Wright, Numerical Optimization, Alg. 7.5);
- "profile": variable projection (Golub & Pereyra, SIAM J. Numer. Anal. 10 (1973)): the
  parameters other than damping are solved by optax.lbfgs for each damping value at no
  solve cost (they only combine the basis statistics), and the damping by BFGS with
  backtracking (Armijo) on the profiled loss, whose gradient is the partial derivative
  at the inner optimum (envelope theorem) through a VJP of the basis; the first step is
  0.3 in u and, where the loss shows no positive curvature, accepted steps double.

Each returns (u, iterations, converged) and appends the loss per iteration to `history`.
"""
from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .loss import Objective, objective_value_and_grad
from .problem import CalibrationProblem

__all__ = ["run_joint", "run_profile"]


class _Bar:
    """A rich progress bar (or nothing when disabled)."""

    def __init__(self, enabled: bool, total: int):
        self.p = None
        if enabled:
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self.p = Progress(TextColumn("calibrate"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                              TextColumn("loss {task.fields[loss]:.4e}"), TimeElapsedColumn(), transient=True)
            self.task = self.p.add_task("fit", total=total, loss=float("nan"))

    def __enter__(self):
        if self.p:
            self.p.start()
        return self

    def update(self, it: int, loss: float) -> None:
        if self.p:
            self.p.update(self.task, completed=it, loss=loss)

    def __exit__(self, *exc):
        if self.p:
            self.p.stop()


def run_joint(prob: CalibrationProblem, u, history: list):
    """optax.adam or optax.lbfgs on all parameters (`prob.config.method`)."""
    import optax

    cfg = prob.config
    opt = optax.adam(cfg.learning_rate) if cfg.method == "adam" else optax.lbfgs()
    state = opt.init(u)
    best, best_u, stall, it, conv = np.inf, u, 0, 0, False
    with _Bar(cfg.progress, cfg.max_iter) as bar:
        for it in range(1, cfg.max_iter + 1):
            val, g = prob.value_and_grad(u)
            val = float(val)
            history.append(val)
            if val < best * (1 - cfg.tol) - 1e-15:
                best, best_u, stall = val, u, 0
            else:
                stall += 1
            bar.update(it, val)
            if stall >= cfg.patience or float(jnp.max(jnp.abs(g))) < 1e-10:
                conv = True
                break
            if cfg.method == "adam":
                upd, state = opt.update(g, state, u)
            else:
                upd, state = opt.update(g, state, u, value=val, grad=g, value_fn=prob.loss)
            u = optax.apply_updates(u, upd)
    return best_u, it, conv


@eqx.filter_jit
def _inner(objective: Objective, u_full, st, free_idx: tuple, iters: int = 100):
    """optax.lbfgs on the entries free_idx of u for fixed basis statistics st (no solves):
    (u_opt, loss, dloss/dst, dloss/du) at the optimum."""
    import optax

    if free_idx:
        fi = jnp.asarray(free_idx)
        opt = optax.lbfgs()
        f = lambda w: objective.loss(u_full.at[fi].set(w), st)
        vg = optax.value_and_grad_from_state(f)

        def step(carry, _):
            w, s = carry
            val, g = vg(w, state=s)
            upd, s = opt.update(g, s, w, value=val, grad=g, value_fn=f)
            return (optax.apply_updates(w, upd), s), val

        (w, _), _ = jax.lax.scan(step, (u_full[fi], opt.init(u_full[fi])), None, length=iters)
        u_full = u_full.at[fi].set(w)
    val, (gu, gst) = objective_value_and_grad(objective, u_full, st)
    return u_full, val, gst, gu


class _Profiled:
    """The profiled loss of the damping entries (value, gradient, inner optimum); keeps
    the inner optimum as the next warm start and the evaluations of the current run."""

    def __init__(self, prob: CalibrationProblem, u):
        self.prob, self.u = prob, u
        self.di = jnp.asarray(prob.params.index("damping"), dtype=int)
        self.others = tuple(i for i in range(len(prob.names)) if i not in prob.params.index("damping"))
        self.seen: dict = {}

    def __call__(self, ud):
        key = tuple(np.round(np.asarray(ud), 12))
        if key not in self.seen:
            u = self.u.at[self.di].set(ud)
            uf, val, gst, gu = _inner(self.prob.objective, u, self.prob.gram(u), self.others)
            gd = (self.prob.gram_vjp(uf, gst) + gu)[self.di]
            self.u = uf
            self.seen[key] = (float(val), gd, uf)
        return self.seen[key]


def run_profile(prob: CalibrationProblem, u, history: list):
    """Variable projection: outer BFGS over damping, inner L-BFGS (no solves) over the rest."""
    cfg = prob.config
    f = _Profiled(prob, u)
    if not prob.params.index("damping"):
        val, _, uf = f(jnp.zeros(0))
        history.append(val)
        return uf, 1, True
    ud = u[f.di]
    val, g, uf = f(ud)
    history.append(val)
    k = ud.shape[0]
    Hinv = jnp.eye(k) * (0.3 / max(float(jnp.max(jnp.abs(g))), 1e-12))      # a first step of 0.3 in u
    it, conv = 0, False
    with _Bar(cfg.progress, cfg.max_iter) as bar:
        for it in range(1, cfg.max_iter + 1):
            step = jnp.clip(-Hinv @ g, -1.0, 1.0)
            t = 1.0
            for _ in range(8):                                  # backtracking (Armijo)
                v2, g2, uf2 = f(ud + t * step)
                if v2 <= val + 1e-4 * t * float(g @ step):
                    break
                t *= 0.5
            s, yv = t * step, g2 - g
            if float(s @ yv) > 1e-16:                           # BFGS update of the inverse Hessian
                rho, eye = 1.0 / float(s @ yv), jnp.eye(k)
                Hinv = (eye - rho * jnp.outer(s, yv)) @ Hinv @ (eye - rho * jnp.outer(yv, s)) + rho * jnp.outer(s, s)
            elif t == 1.0:                                      # no positive curvature: longer steps
                Hinv = 2.0 * Hinv
            rel = (val - v2) / max(abs(val), 1e-300)
            if v2 < val:
                ud, val, g, uf = ud + s, v2, g2, uf2
            history.append(val)
            bar.update(it, val)
            if (0 <= rel < cfg.tol * 1e3 and it > 1) or float(jnp.max(jnp.abs(g))) < 1e-7 or (v2 >= val and t < 0.01):
                conv = True
                break
            if _held_by_bounds(prob, ud, g):
                conv = True
                break
    return uf, it, conv


def _held_by_bounds(prob: CalibrationProblem, ud, g) -> bool:
    """Every damping entry (unconstrained ud, profiled gradient g) on a bound
    (`Parameters.on_bounds`), the gradient pushing it outwards (u grows towards the upper
    bound: g < 0 there, g > 0 at the lower one)."""
    par = prob.params
    i = jnp.asarray(par.index("damping"))
    x = np.asarray(par.to_x(jnp.asarray(prob.u0).at[i].set(ud)))
    upper = np.asarray(ud) > 0                                  # the sigmoid's upper half
    outward = np.where(upper, np.asarray(g) < 0, np.asarray(g) > 0)
    return bool(np.all(par.on_bounds(x)[np.asarray(i)] & outward))
