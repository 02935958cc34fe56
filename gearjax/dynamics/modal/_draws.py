"""Per-draw data of a batch and the state-independent force: the meshes' draws (`_MeshDraw`,
`_Draws`), a batched excitation's force, mean and jumps (`_exc_force`, `_exc_mean`,
`_exc_jumps`), f and dk at a phase (`_force_at`), a jump-free GMS folded into its
excitation's table (`_combine`), a tooth fault's displacement force added
(`_with_fault_force`), MeshExcitations tabulated (`_tabulate`) and whether their pair
curves jump (`excitation_has_jumps`).
"""
from __future__ import annotations

import dataclasses
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..._interp import wrap_int
from ...mesh.excitation_base import PeriodicForce, combine, period_grid
from ._events import BatchedGMS, _gms_value, _table_lookup


class _MeshDraw(eqx.Module):
    """Per-draw inputs of one mesh."""

    nu: jnp.ndarray            # (B,) nominal mesh frequency [meshes/s]
    u_s0: jnp.ndarray          # (B,) the driver's static rotation under F_const [rad]
    gms: Any                   # (n_phase,) shared, or BatchedGMS
    k_mean: jnp.ndarray        # scalar
    offset: Any                # None, or (B, n_phase) crowning force offset
    exc: Any                   # None, MeshExcitation or PeriodicForce (batched)
    exc_events: bool = eqx.field(static=True)
    exc_nominal: bool = eqx.field(static=True)    # excitation looked up by the nominal phase
    combined: bool = eqx.field(static=True, default=False)   # exc's table holds all of f (dk d_ref too)
    periods: int = eqx.field(static=True, default=1)         # mesh periods of a shared gms table


class _Draws(eqx.Module):
    meshes: tuple
    d_ref: jnp.ndarray         # (R, B) reference compressions (tilt rows 0): the dk split's
    d_o: jnp.ndarray           # (R, B) d - d_ref - b . q~ (the chain's offset)
    c0: jnp.ndarray            # (n_ch, B) per-draw channel constants


def _exc_force(exc, tau):
    """Batched excitation (leading axis B) at tau (T, B) -> (T, B) [N]."""
    return jax.vmap(lambda e, t: e.force(t), in_axes=(0, 1), out_axes=1)(exc, tau)


def _exc_mean(exc, B):
    """Mean over the hunting period of a batched excitation's force (B,) [N]: for a
    MeshExcitation (1/z_p) sum_i int P_i + (1/z_g) sum_j int G_j per mesh period (one
    pair engages per mesh period; the curves are linear between their lam points)."""
    if exc is None:
        return jnp.zeros(B)
    if exc.pair_curves:
        n = exc.P.shape[-1]
        trap = lambda A: jnp.sum(A, -1) - 0.5 * (A[..., 0] + A[..., -1])
        dx = exc.eps_alpha * exc.lam_max / (n - 1)                           # (B,) per lam point
        return dx * (jnp.mean(trap(exc.P), -1) + jnp.mean(trap(exc.G), -1))
    return jnp.mean(exc.values, -1)


def _exc_jumps(exc, n, kind: str):
    """Jumps (n_ev, B) of a batched MeshExcitation at the crossing counts n (n_ev, B):
    'in': pair n engages (J = F_n(0)); 'out': pair n - floor(eps') leaves (J = -F(end))."""
    eps_p = exc.eps_alpha * exc.lam_max                     # (B,)
    if kind == "in":
        m = n
        col = 0
    else:
        m = n - jnp.floor(eps_p)[None]
        col = -1
    ip = wrap_int(m, exc.z_p)
    ig = wrap_int(m, exc.z_g)
    Pc = exc.P[:, :, col]                                    # (B, z_p)
    Gc = exc.G[:, :, col]
    val = jnp.take_along_axis(Pc.T, ip, 0) + jnp.take_along_axis(Gc.T, ig, 0)
    return val if kind == "in" else -val


def _force_at(md, tau, tau_e, d_ref0):
    """Mesh md's state-independent force f and dk at tau (T, B) (profile force at tau_e)."""
    k, _ = _gms_value(md.gms, (), tau, md.periods)
    dk = k - md.k_mean
    f = dk * d_ref0[None]
    if md.exc is not None:
        f = f + _exc_force(md.exc, tau_e)
    if md.offset is not None:
        f = f + _table_lookup(md.offset, tau)
    return f, dk


def _combine(md, d_ref0, cells):
    """A mesh whose profile force is a hunting-period table looked up by the mesh phase and
    whose GMS has no jumps: its table gets dk d_ref (and the crowning offset) added, so f
    is one gather pair per sub-sample. Exact: the table's grid (n_per_mesh a multiple of
    the GMS table's points) holds every kink of the interpolated GMS."""
    e = md.exc
    if isinstance(md.gms, BatchedGMS):
        n_g, P = md.gms.table.shape[-1] // md.gms.n_periods, md.gms.n_periods
    else:
        n_g, P = md.gms.shape[-1] // md.periods, md.periods
    if (not isinstance(e, PeriodicForce) or md.exc_nominal or md.exc_events or cells
            or e.n_per_mesh % n_g != 0 or e.hunting_period % P != 0
            or (md.offset is not None and e.n_per_mesh % md.offset.shape[-1])):
        return md
    tau = period_grid(e.hunting_period, e.n_per_mesh)
    B = e.values.shape[0]
    tt = jnp.broadcast_to(tau[:, None], (tau.shape[0], B))
    k, _ = _gms_value(md.gms, (), tt, md.periods)
    add = (k - md.k_mean) * d_ref0[None]
    if md.offset is not None:
        add = add + _table_lookup(md.offset, tt)
    e2 = eqx.tree_at(lambda z: z.values, e, e.values + add.T)
    return dataclasses.replace(md, exc=e2, combined=True)


def _with_fault_force(e, fault, B: int):
    """A batched excitation e (None, MeshExcitation or PeriodicForce) plus a tooth fault's
    displacement force (`gearjax.mesh.faults.FaultForce`, shared by the draws) as one
    batched `PeriodicForce` over lcm(e's period, the fault's) mesh periods, at the fault
    table's points per mesh (e keeps its lookup phase: the fault's force is looked up by it)."""
    n = int(fault.n_per_mesh)
    if e is None:
        vals = jnp.broadcast_to(fault.values, (B, fault.values.shape[-1]))
        return PeriodicForce(values=vals, n_per_mesh=n, lookup="mesh")
    f = dataclasses.replace(fault, lookup=e.lookup)
    return jax.vmap(lambda ee: combine((ee, f)).tabulate(n))(e)


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def excitation_has_jumps(exc) -> bool:
    """Whether a batched MeshExcitation's pair curves start or end at a nonzero force
    (spur pairs: yes; helical smooth-mode pairs grow from zero). Traced: assume yes."""
    if exc is None or not exc.pair_curves:
        return False
    if not (_is_concrete(exc.P) and _is_concrete(exc.G)):
        return True
    P, G = np.asarray(exc.P), np.asarray(exc.G)
    ends = max(np.max(np.abs(P[..., [0, -1]])), np.max(np.abs(G[..., [0, -1]])))
    scale = max(np.max(np.abs(P)), np.max(np.abs(G)), 1e-300)
    return bool(ends > 1e-9 * scale)


def _tabulate(exc, n_per_mesh: int):
    """A batched MeshExcitation as batched `PeriodicForce` tables over its hunting period
    (traceable; the force is then one gather pair per evaluation)."""
    return jax.vmap(lambda e: e.tabulate(n_per_mesh))(exc)
