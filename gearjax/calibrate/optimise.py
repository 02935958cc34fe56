"""Optimisers of the calibration loss (early stopping on the relative loss decrease).

- "adam": optax.adam on all parameters jointly (Kingma & Ba, ICLR 2015);
- "lbfgs": optax.lbfgs jointly (Nocedal & Wright, Numerical Optimization, Alg. 7.5);
- "profile": variable projection (Golub & Pereyra, SIAM J. Numer. Anal. 10 (1973)): the
  parameters other than damping are solved by optax.lbfgs for each damping value at no
  solve cost (they only combine the basis statistics), and the damping by projected BFGS
  with backtracking (Armijo) on the profiled loss in the bounded coordinate (the fraction
  of the log-range, `run_profile`), whose gradient is the partial derivative at the
  inner optimum (envelope theorem) through a VJP of the basis; the first step is 0.3 in
  u and, where the loss shows no positive curvature, accepted steps double.

Each returns (u, iterations, converged) and appends the loss per iteration to `history`.
"""
from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .loss import Objective, objective_value_and_grad
from .parameters import ON_BOUND
from .problem import CalibrationProblem

__all__ = ["run_joint", "run_profile", "inner_fit"]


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
def inner_fit(objective: Objective, u_full, st, free_idx: tuple, iters: int = 100):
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
    """The profiled loss of the damping entries: value (basis solves and the inner
    optimum) and, on demand, its gradient (`basis_stats_vjp`; one damping group: a JVP,
    about twice the solves' cost); keeps the inner optimum as the next warm start."""

    def __init__(self, prob: CalibrationProblem, u):
        self.prob, self.u = prob, u
        self.di = jnp.asarray(prob.params.index("damping"), dtype=int)
        self.others = tuple(i for i in range(len(prob.names)) if i not in prob.params.index("damping"))
        self.seen: dict = {}

    def _key(self, ud):
        return tuple(np.round(np.asarray(ud), 12))

    def value(self, ud):
        """(profiled loss, inner optimum u) at the damping entries ud (unconstrained)."""
        key = self._key(ud)
        if key not in self.seen:
            u = self.u.at[self.di].set(ud)
            self.seen[key] = {"st": self.prob.gram(u)}
            self._minimise(key, u)
        e = self.seen[key]
        return e["val"], e["u"]

    def _minimise(self, key, u) -> bool:
        """The inner minimisation from u at the cached statistics of `key`; kept (and the
        gradient reset) where it is the first or lower. True where it was."""
        e = self.seen[key]
        uf, val, gst, gu = inner_fit(self.prob.objective, u, e["st"], self.others)
        if "val" in e and not float(val) < e["val"]:
            return False
        e.update(val=float(val), u=uf, gst=gst, gu=gu, grad=None)
        self.u = uf
        return True

    def restart(self, ud, starts) -> bool:
        """The inner minimisation at ud again from each of `starts` (full u vectors; their
        damping entries replaced by ud): True where one found a lower profiled loss (kept)."""
        self.value(ud)
        key = self._key(ud)
        better = False
        for s0 in starts:
            better |= self._minimise(key, jnp.asarray(s0).at[self.di].set(ud))
        self.u = self.seen[key]["u"]
        return better

    def grad(self, ud):
        """d profiled loss / d ud (envelope theorem: the partial derivative at the inner optimum)."""
        self.value(ud)
        e = self.seen[self._key(ud)]
        if e["grad"] is None:
            e["grad"] = (self.prob.gram_vjp(e["u"], e["gst"]) + e["gu"])[self.di]
        return e["grad"]


# The damping search's box in p = sigmoid(u), the fraction of the log-range (parameters
# module): inside ON_BOUND of a bound, so that the end point counts as on it.
_P_EDGE = 0.5 * ON_BOUND
# Steps shorter than this in p end the search: 1e-4 of the log-range is a relative change
# of the damping of 2.3e-4 for the range 0.01-0.1, far inside its uncertainty.
_P_TOL = 1e-4
# Descents after a restart of the inner minimisation found a lower loss (`run_profile`).
_MAX_RESTARTS = 3


def _logit(p):
    """u of p = sigmoid(u)."""
    return jnp.log(p) - jnp.log1p(-p)


def run_profile(prob: CalibrationProblem, u, history: list, starts=()):
    """Variable projection: outer projected BFGS over the damping (`_descend`), inner
    L-BFGS (no solves) over the rest. starts: full u vectors; at the damping where the
    descent ends, the inner minimisation is run again from each of them (their damping
    entries replaced; no solves), and where one gives a lower loss the descent resumes from
    it (at most _MAX_RESTARTS times): the inner problem can be multimodal (a path's
    resonance frequency), and the descent's warm starts keep the basin of its start."""
    f = _Profiled(prob, u)
    p = jnp.clip(jax.nn.sigmoid(u[f.di]), _P_EDGE, 1 - _P_EDGE)
    its, conv = 0, True
    for _ in range(_MAX_RESTARTS + 1):
        if prob.params.index("damping"):
            p, it, conv = _descend(prob, f, p, history)
            its += it
        else:
            history.append(f.value(_logit(p))[0])
            its = 1
        if not (starts and f.restart(_logit(p), starts)):
            break
        history.append(f.value(_logit(p))[0])
    return f.value(_logit(p))[1], its, conv


def _descend(prob: CalibrationProblem, f: _Profiled, p, history: list):
    """Projected BFGS over the damping in p = sigmoid(u), the fraction of each damping's
    log-range, on the box [_P_EDGE, 1 - _P_EDGE] (a bound is reached in one step, not
    approached along the sigmoid), with an active set and backtracking along the
    projection arc (Bertsekas, SIAM J. Control Optim. 20 (1982); Nocedal & Wright Sec. 16.7):
    an entry on a bound with its gradient pushing outwards is held; the rest take the BFGS
    step, the first 0.3 in u. Gradients (twice the solves of a value) are computed only at
    accepted points. Returns (p, iterations, converged)."""
    cfg = prob.config
    val, _ = f.value(_logit(p))
    gp = f.grad(_logit(p)) / (p * (1 - p))                        # d loss / d p
    history.append(val)
    k = p.shape[0]
    # a first step of 0.3 in u (the profiled loss can be multimodal in the damping: a long
    # first step may land in another basin than the start's)
    Hinv = jnp.eye(k) * (0.3 * float(jnp.min(p * (1 - p))) / max(float(jnp.max(jnp.abs(gp))), 1e-12))
    it, conv = 0, False
    with _Bar(cfg.progress, cfg.max_iter) as bar:
        for it in range(1, cfg.max_iter + 1):
            held = ((p <= _P_EDGE) & (gp > 0)) | ((p >= 1 - _P_EDGE) & (gp < 0))
            if bool(jnp.all(held)):
                conv = True
                break
            free = (~held).astype(jnp.float64)
            H = Hinv * jnp.outer(free, free)                     # the free entries' block
            step = jnp.clip(-H @ gp, -0.5, 0.5)
            t, v2 = 1.0, np.inf
            for _ in range(8):                                   # Armijo along the projection arc
                p2 = jnp.clip(p + t * step, _P_EDGE, 1 - _P_EDGE)
                if float(jnp.max(jnp.abs(p2 - p))) < _P_TOL:
                    break
                v2, _ = f.value(_logit(p2))
                if v2 <= val + 1e-4 * float(gp @ (p2 - p)):
                    break
                t *= 0.5
            if not v2 < val:                                     # no decrease along the arc: done
                conv = True
                break
            rel = (val - v2) / max(abs(val), 1e-300)
            if rel < cfg.tol * 1e3 and it > 1:                   # converged: no gradient needed
                p, val = p2, v2
                history.append(val)
                conv = True
                break
            g2 = f.grad(_logit(p2)) / (p2 * (1 - p2))
            s, yv = (p2 - p) * free, (g2 - gp) * free
            if float(s @ yv) > 1e-16:                            # BFGS update of the inverse Hessian
                rho, eye = 1.0 / float(s @ yv), jnp.eye(k)
                Hinv = (eye - rho * jnp.outer(s, yv)) @ Hinv @ (eye - rho * jnp.outer(yv, s)) + rho * jnp.outer(s, s)
            elif t == 1.0:                                       # no positive curvature: longer steps
                Hinv = 2.0 * Hinv
            p, val, gp = p2, v2, g2
            history.append(val)
            bar.update(it, val)
            if float(jnp.max(jnp.abs(gp * p * (1 - p)))) < 1e-7:
                conv = True
                break
    return p, it, conv
