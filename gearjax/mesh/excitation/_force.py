"""`MeshExcitation`: the per-tooth force curves of a draw, the force they add up to at a
mesh phase, and that force over one hunting period."""
from __future__ import annotations

import math
import typing

import equinox as eqx
import jax
import jax.numpy as jnp

from ..._interp import wrap_int
from ..excitation_base import AbstractExcitation, period_grid


@typing.final
class MeshExcitation(AbstractExcitation):
    """Per-tooth excitation curves of a draw (pytree; vmappable over draws).

    P: (z_p, n) [N], pinion tooth i's force on the lam_lead grid linspace(0, lam_max, n);
    G: (z_g, n) [N], gear tooth j's; lam_max = 1 + eps_beta / eps_alpha; eps_alpha: the
    transverse contact ratio; n_pairs: pairs checked per instant (static); lookup (static):
    the phase `OdeModel` evaluates the force at, "mesh" (that of the mesh stiffness) or
    "nominal" (the nominal input-shaft angle, as the group's model).
    """

    P: jax.Array
    G: jax.Array
    lam_max: jax.Array
    eps_alpha: jax.Array
    n_pairs: int = eqx.field(static=True)
    lookup: str = eqx.field(static=True, default="mesh")

    @property
    def z_p(self) -> int:
        return self.P.shape[-2]

    @property
    def z_g(self) -> int:
        return self.G.shape[-2]

    @property
    def hunting_period(self) -> int:
        """lcm(z_p, z_g) [mesh periods]."""
        return math.lcm(self.z_p, self.z_g)

    @property
    def pair_curves(self) -> bool:
        """True: the force is the sum of the engaged pairs' per-tooth curves P and G."""
        return True

    def scaled(self, s):
        """The same excitation with its force tables multiplied by s (scalar, or one
        factor per draw of a batch: shape (B,)); the geometry fields are untouched."""
        s = jnp.asarray(s, jnp.float64)
        s = s.reshape(s.shape + (1, 1)) if s.ndim else s
        return eqx.tree_at(lambda e: (e.P, e.G), self, (self.P * s, self.G * s))

    def force(self, tau):
        """Total excitation force [N] at mesh phase(s) tau [mesh periods] (any real array)."""
        return _force(self, jnp.asarray(tau, jnp.float64))


@eqx.filter_jit
def _force(exc: MeshExcitation, tau):
    j = jnp.arange(exc.n_pairs, dtype=jnp.float64)
    m = jnp.floor(tau)[..., None] - j                       # engagement mesh count of each pair
    lam = (tau[..., None] - m) / exc.eps_alpha
    ip = wrap_int(m, exc.z_p)                               # pinion / gear tooth in that pair
    ig = wrap_int(m, exc.z_g)
    n = exc.P.shape[-1]
    u = lam / exc.lam_max * (n - 1)
    i0 = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, n - 2)
    t = jnp.clip(u - i0, 0.0, 1.0)
    val = (exc.P[ip, i0] * (1.0 - t) + exc.P[ip, i0 + 1] * t
           + exc.G[ig, i0] * (1.0 - t) + exc.G[ig, i0 + 1] * t)
    inside = (lam >= 0.0) & (lam <= exc.lam_max)
    return jnp.sum(jnp.where(inside, val, 0.0), -1)


def force_over_hunting_period(exc: AbstractExcitation, n_per_mesh: int = 64):
    """(tau, force): the excitation [N] at tau = k / n_per_mesh over one hunting period
    lcm(z_p, z_g) meshes (a power-of-two n_per_mesh makes tau + period exact)."""
    if isinstance(n_per_mesh, bool) or not isinstance(n_per_mesh, int) or not 1 <= n_per_mesh <= 100_000:
        raise ValueError(f"n_per_mesh = {n_per_mesh!r} is outside its valid range [1, 100000]")
    tau = period_grid(exc.hunting_period, n_per_mesh)
    return tau, exc.force(tau)
