"""Parabolic lead crowning through the slices: loaded GMS and its transmission-error force.

Lead crowning removes material towards both face ends: on each wheel the flank is
relieved by C_b (2 z / W)^2 at axial position z from the face centre (C_b = crowning
height at each face end, `crowning_um`; ISO 21771 / ISO 6336-1 "C_beta"). The pair's gap
along a contact line is therefore g(z) = 2 C_b (2 z / W)^2, a deviation that the slices
carry, each its own (paper Sec. 2.2: every slice is a spur pair; Eq. 5 sums them).

A slice touches only where the mesh compression delta exceeds its gap, so the mesh force
is F(delta) = sum_pairs W int_0^1 k'(lam(zeta)) max(delta - g(zeta), 0) dzeta (slice at
axial fraction zeta from the leading face end sits at lam = lam_lead - zeta r, as in
`stiffness.py`). Under the static mesh force F_0 that the brake torque sets, delta_0(tau)
solves F(delta_0) = F_0 at every mesh phase; the loaded GMS is k_L = dF/ddelta (the
stiffness of the slices in contact) and the mesh force is linearised about it:
F = k_L delta + e_c with e_c(tau) = F_0 - k_L delta_0 (the loaded transmission error's
force). Without crowning, k_L is the unloaded GMS and e_c = 0. The load therefore moves
to the face centre and the loaded width, hence the GMS, grows with the load.

Smooth mode integrates the active interval with 32-point Gauss-Legendre quadrature on
the contact line (exact bounds from the parabola: differentiable in load, crowning and
geometry); paper mode sums the Table-1 slices with their own gaps.

Scope: the loaded GMS and its offset replace the unloaded ones in the mesh force; the
profile-error excitation (sum_n k_n e_n) still weights the slices with the unloaded
(full-face) stiffness, and the modal damping and natural frequencies use the unloaded
mean stiffness (the linear split of `dynamics.assembly.MeshData.k_lin`).
"""
from __future__ import annotations

import typing

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .geometry import GearPair
from .stiffness import GMSOptions, StiffnessTable, paper_slices

__all__ = ["CrownedMesh", "crowned_mesh", "loaded_mesh"]

_GL_X, _GL_W = np.polynomial.legendre.leggauss(32)
NEWTON_ITERATIONS = 40


@typing.final
class CrownedMesh(eqx.Module):
    """What the loaded GMS of a crowned mesh needs (a pytree; built at assembly)."""

    pair: GearPair
    table: StiffnessTable
    options: GMSOptions
    n_pairs: int = eqx.field(static=True)
    n_slices: typing.Optional[int] = eqx.field(static=True)
    spur: bool = eqx.field(static=True, default=False)


def crowned_mesh(pair: GearPair, table: StiffnessTable, options: GMSOptions, n_pairs: int,
                 n_slices: typing.Optional[int]) -> CrownedMesh:
    """Built from a concrete pair (its helix angle decides the spur branch of paper mode)."""
    return CrownedMesh(pair=pair, table=table, options=options, n_pairs=n_pairs, n_slices=n_slices,
                       spur=float(pair.beta) == 0.0)


def _gap(pair: GearPair, zeta):
    """Pair gap [m] of the slice at axial fraction zeta (both wheels crowned)."""
    return 2.0 * pair.crowning * (2.0 * zeta - 1.0) ** 2


def _pair_force_smooth(cm: CrownedMesh, lam_lead, delta):
    """(F, dF/ddelta) of one pair at lam_lead (any shape) for compression delta [m]."""
    pair, table = cm.pair, cm.table
    r = pair.eps_beta / pair.eps_alpha
    spur = r < 1e-12
    r_safe = jnp.where(spur, 1.0, r)
    c = jnp.maximum(pair.crowning, 1e-30)
    a = jnp.clip(jnp.sqrt(jnp.maximum(delta, 0.0) / (2.0 * c)), 0.0, 1.0)     # |2 zeta - 1| < a
    lo = 0.5 - 0.5 * a
    hi = 0.5 + 0.5 * a
    lo_h = jnp.maximum(lo, (lam_lead - 1.0) / r_safe)                          # lam in [0, 1]
    hi_h = jnp.minimum(hi, lam_lead / r_safe)
    lo = jnp.where(spur, jnp.where((lam_lead >= 0) & (lam_lead <= 1), lo, hi), lo_h)
    hi = jnp.where(spur, hi, hi_h)
    span = jnp.maximum(hi - lo, 0.0)
    zeta = lo[..., None] + span[..., None] * 0.5 * (jnp.asarray(_GL_X) + 1.0)
    w = span[..., None] * 0.5 * jnp.asarray(_GL_W)
    lam = jnp.where(spur, lam_lead[..., None], lam_lead[..., None] - zeta * r)
    kp = table.value(jnp.clip(lam, 0.0, 1.0))
    gap = _gap(pair, zeta)
    F = pair.width * jnp.sum(w * kp * jnp.maximum(delta[..., None] - gap, 0.0), -1)
    K = pair.width * jnp.sum(w * kp * (delta[..., None] > gap), -1)
    return F, K


def _pair_force_paper(cm: CrownedMesh, lam_lead, delta):
    """Paper mode: the Table-1 slices, each with its own gap; a spur pair (r = 0) has
    every slice at lam_lead (in contact for lam_lead in [0, 1])."""
    pair = cm.pair
    ws = cm.options.slice_width_um * 1e-6
    zeta = jnp.arange(1, cm.n_slices + 1) * ws / pair.width          # slice n's axial fraction
    gap = _gap(pair, zeta)
    if cm.spur:
        inside = (lam_lead >= 0.0) & (lam_lead <= 1.0)
        k_n = jnp.where(inside[..., None], ws * cm.table.value(jnp.clip(lam_lead, 0.0, 1.0))[..., None], 0.0)
        k_n = jnp.broadcast_to(k_n, lam_lead.shape + (cm.n_slices,))
    else:
        _, k_n = paper_slices(pair, cm.table, lam_lead, cm.options, cm.n_slices)
    d = delta[..., None]
    return jnp.sum(k_n * jnp.maximum(d - gap, 0.0), -1), jnp.sum(k_n * (d > gap), -1)


def _mesh_force(cm: CrownedMesh, tau, delta):
    """(F, k_L) [N, N/m] of the whole mesh at phases tau (n,) and compressions delta (n,)."""
    j = jnp.arange(cm.n_pairs, dtype=jnp.float64)
    lam = (jnp.mod(tau, 1.0)[:, None] + j) / cm.pair.eps_alpha
    one = _pair_force_paper if cm.options.mode == "paper" else _pair_force_smooth
    F, K = one(cm, lam, jnp.broadcast_to(delta[:, None], lam.shape))
    return jnp.sum(F, -1), jnp.sum(K, -1)


def loaded_mesh(cm: CrownedMesh, force_n, gms_unloaded):
    """Loaded GMS k_L(tau) [N/m] and the force offset e_c(tau) [N] on the table grid of
    `gms_unloaded` (n_phase points over one mesh period) for the static mesh force
    force_n [N] (>= 0; traceable). Newton on the convex, increasing F(delta) from the
    uncrowned deflection below the root (monotone convergence)."""
    n = gms_unloaded.shape[-1]
    tau = jnp.arange(n, dtype=jnp.float64) / n
    F0 = jnp.maximum(jnp.asarray(force_n, jnp.float64), 1e-3)     # a touch of load: contact defined
    delta = F0 / gms_unloaded

    def newton(_, d):
        F, K = _mesh_force(cm, tau, d)
        return d + (F0 - F) / jnp.maximum(K, 1e-6 * gms_unloaded)

    delta = jax.lax.fori_loop(0, NEWTON_ITERATIONS, newton, delta)
    _, K = _mesh_force(cm, tau, delta)
    return K, F0 - K * delta
