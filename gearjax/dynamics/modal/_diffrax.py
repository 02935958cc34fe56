"""The modal solver as diffrax pieces: `ModalTerm` (the model in modal coordinates for one
batch, with its continuous vector field), `ModalETDRK4` (a `diffrax.AbstractSolver` that
advances `n_sb` blocks per step) and the interpolation that returns a step's end state
exactly, so the saved block outputs are the solver state.
"""
from __future__ import annotations

from typing import Callable, ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from ._draws import _Draws, _exc_force
from ._events import _gms_value, _table_lookup
from ._plan import _Plan, _Static
from ._step import _macro_step


class _EndpointInterpolation(diffrax.LocalLinearInterpolation):
    """Linear interpolation that returns the step's end state exactly at its end (the
    saved block outputs are the solver state at the block grid, so nothing is
    interpolated)."""

    def evaluate(self, t0, t1=None, left: bool = True):
        if t1 is not None:
            return super().evaluate(t0, t1, left)
        lin = super().evaluate(t0, None, left)
        at_end = t0 >= self.t1
        at_start = t0 <= self.t0
        return jax.tree_util.tree_map(lambda a, y0, y1: jnp.where(at_end, y1, jnp.where(at_start, y0, a)),
                                      lin, self.y0, self.y1)


class ModalTerm(diffrax.AbstractTerm):
    """The model in modal coordinates (package doc) for one batch: the draw-independent
    plan and the per-draw data. State y = (Y (2 n_active, B), block outputs (K, n_ch, B)).
    `vf` is the continuous vector field (exact table lookups); `ModalETDRK4` steps it."""

    plan: _Plan
    draws: _Draws
    st: _Static = eqx.field(static=True)

    def vf(self, t, y, args):
        Y, out = y
        pl, st, dr = self.plan, self.st, self.draws
        n_a = st.n_active
        q, p = Y[:n_a].astype(jnp.float64), Y[n_a:].astype(jnp.float64)
        t = jnp.asarray(t, jnp.float64)
        force = jnp.zeros_like(q)
        for j, md in enumerate(dr.meshes):
            tau_n = md.nu * t
            tau = tau_n + (pl.cph[j] * (pl.g[j] @ q + md.u_s0) if st.phase == "state" else 0.0)
            k, _ = _gms_value(md.gms, st.gms_cells[j], tau[None], md.periods)
            dk = k[0] - md.k_mean
            for r in (2 * j, 2 * j + 1):
                d = dr.d_ref[r] + dr.d_o[r] + pl.b[r] @ q
                force = force - pl.b[r][:, None] * (pl.kappa[r] * dk * d)[None]
            f = jnp.zeros_like(dk)
            if md.exc is not None:
                f = f + _exc_force(md.exc, (tau_n if md.exc_nominal else tau)[None])[0]
            if md.offset is not None:
                f = f + _table_lookup(md.offset, tau[None])[0]
            force = force - pl.b[2 * j][:, None] * f[None]
        acc = force - pl.w[:, None] ** 2 * q - pl.c[:, None] * p
        return jnp.concatenate([p, acc]).astype(Y.dtype), jnp.zeros_like(out)

    def contr(self, t0, t1, **kwargs):
        return t1 - t0

    def prod(self, vf, control):
        return jax.tree_util.tree_map(lambda v: v * control, vf)


def _unwrap(terms):
    """The ModalTerm inside diffrax's wrappers (forward time only)."""
    while not isinstance(terms, ModalTerm) and hasattr(terms, "term"):
        terms = terms.term
    if not isinstance(terms, ModalTerm):
        raise ValueError(f"ModalETDRK4 needs a ModalTerm, got {type(terms).__name__}")
    return terms


class ModalETDRK4(diffrax.AbstractSolver):
    """ETDRK4 in modal coordinates with exact state-independent forcing and located jumps
    (package doc), one step per block of output samples. Use with `ModalTerm`, `StepTo`
    on the block grid and `SaveAt(ts=block ends)`."""

    term_structure: ClassVar = ModalTerm
    interpolation_cls: ClassVar[Callable[..., diffrax.LocalLinearInterpolation]] = _EndpointInterpolation

    def order(self, terms):
        return 4

    def init(self, terms, t0, t1, y0, args):
        return None

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del solver_state, made_jump, t1
        term = _unwrap(terms)
        st = term.st
        Y = y0[0].astype(jnp.dtype(st.dtype))      # diffrax may hand the state back promoted

        def block(Yc, i):
            return _macro_step(term.plan, st, term.draws, t0 + i * (st.K / st.fs), Yc)

        Y1, out = jax.lax.scan(block, Y, jnp.arange(st.n_sb, dtype=jnp.float64))   # (n_sb, K, n_ch, B)
        out = out.reshape((st.n_sb * st.K,) + out.shape[2:])
        y1 = (Y1.astype(y0[0].dtype), out.astype(y0[1].dtype))
        return y1, None, dict(y0=y0, y1=y1), None, diffrax.RESULTS.successful

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)
