"""The excitation protocol: what every displacement excitation of a mesh is.

An excitation is the force F(tau) [N] along the mesh's line of action at mesh phase tau
[mesh periods] that a displacement (profile, pitch, eccentricity, fault) adds to the
contact force k_m delta (paper Eq. 17, `gearjax.dynamics.ode.OdeModel`). Every type is a
final subclass of `AbstractExcitation`:

- `force(tau)`: F at phase(s) tau (any real array);
- `lookup` ("mesh" or "nominal", `LOOKUPS`): the phase `OdeModel` looks it up by, the mesh
  phase of the stiffness or the nominal phase of the motor angle (the group's model's
  convention, `DeviationConventions.excitation_phase`);
- `hunting_period`: mesh periods over which F repeats;
- `pair_curves`: whether F is the sum of per-tooth-pair curves that engage and leave at
  integer mesh counts (`MeshExcitation`), the only kind whose jumps the modal solver can
  locate as events and whose closed-form mean it takes;
- `tabulate(n_per_mesh)`: F over the hunting period as a `PeriodicForce` table
  (`period_grid`: tau = k / n_per_mesh), looked up by the same phase.

Here also the two shared pieces: `PeriodicForce` (a tabulated excitation, looked up by
`periodic_lookup`) and the sum of excitations, `combine` (a `SumExcitation`). The types:
`MeshExcitation` (`gearjax.mesh.excitation`: profile and pitch deviations),
`EccentricityForce` (`gearjax.mesh.modulation`), `FaultForce` (`gearjax.mesh.faults`),
`PeriodicForce` and `SumExcitation` (here).
"""
import abc
import math
import typing
from typing import Iterable, Optional

import equinox as eqx
import jax.numpy as jnp

from .._interp import periodic_interp

__all__ = ["AbstractExcitation", "PeriodicForce", "SumExcitation", "combine", "period_grid", "periodic_lookup",
           "LOOKUPS"]

#: phases an excitation can be looked up by (`DeviationConventions.excitation_phase`)
LOOKUPS = ("mesh", "nominal")


def period_grid(periods: int, n_per_mesh: int):
    """tau = k / n_per_mesh, k = 0 .. periods n_per_mesh - 1 [mesh periods]: the points of
    every excitation table (a power-of-two n_per_mesh makes tau + period exact)."""
    return jnp.arange(periods * n_per_mesh, dtype=jnp.float64) / n_per_mesh


def periodic_lookup(values, tau, n_per_mesh: int):
    """A table over whole mesh periods (`period_grid`'s points) at phase(s) tau: linear
    interpolation, periodic in the table's length."""
    return periodic_interp(values, tau * n_per_mesh)


class AbstractExcitation(eqx.Module):
    """A mesh's displacement excitation (module doc); concrete types are final."""

    lookup: eqx.AbstractVar[str]          # (no `from __future__ import annotations` here: equinox reads it)

    @abc.abstractmethod
    def force(self, tau):
        """F [N] at mesh phase(s) tau [mesh periods] (any real array)."""

    @property
    @abc.abstractmethod
    def hunting_period(self) -> int:
        """Mesh periods over which the force repeats."""

    @property
    @abc.abstractmethod
    def pair_curves(self) -> bool:
        """Whether the force is a sum of per-tooth-pair curves (`MeshExcitation`)."""

    def tabulate(self, n_per_mesh: int = 128, periods: Optional[int] = None) -> "PeriodicForce":
        """The force at `period_grid(periods, n_per_mesh)` (periods: default the hunting
        period) as a `PeriodicForce` with the same lookup (traceable; vmap for a batch)."""
        periods = self.hunting_period if periods is None else periods
        return PeriodicForce(values=self.force(period_grid(periods, n_per_mesh)), n_per_mesh=n_per_mesh,
                             lookup=self.lookup)


@typing.final
class PeriodicForce(AbstractExcitation):
    """A mesh excitation tabulated over its period (e.g. the hunting period): force(tau)
    [N] by linear interpolation on tau = k / n_per_mesh (`periodic_lookup`). One gather
    per evaluation, so a batched solve does not pay the per-pair, per-tooth lookups at
    every stage."""

    values: jnp.ndarray                       # (period * n_per_mesh,)
    n_per_mesh: int = eqx.field(static=True)
    lookup: str = eqx.field(static=True, default="mesh")   # phase it is looked up by (OdeModel)

    @staticmethod
    def from_excitation(exc: AbstractExcitation, n_per_mesh: int = 128) -> "PeriodicForce":
        """Tabulate an excitation over its hunting period (works under vmap); keeps its
        lookup phase (`AbstractExcitation.tabulate`)."""
        return exc.tabulate(n_per_mesh)

    @property
    def hunting_period(self) -> int:
        return self.values.shape[-1] // self.n_per_mesh

    @property
    def pair_curves(self) -> bool:
        return False

    def scaled(self, s):
        """The same table multiplied by s (scalar or (B,) per draw)."""
        s = jnp.asarray(s, jnp.float64)
        return eqx.tree_at(lambda e: e.values, self, self.values * (s[..., None] if s.ndim else s))

    def force(self, tau):
        return periodic_lookup(self.values, tau, self.n_per_mesh)


@typing.final
class SumExcitation(AbstractExcitation):
    """The sum of excitations of one mesh (`combine`); all looked up by the same phase
    (`lookup`)."""

    parts: tuple
    lookup: str = eqx.field(static=True, default="mesh")

    @property
    def hunting_period(self) -> int:
        return math.lcm(*(int(p.hunting_period) for p in self.parts))

    @property
    def pair_curves(self) -> bool:
        return False

    def force(self, tau):
        return sum(p.force(tau) for p in self.parts)


def combine(excitations: Iterable[Optional[AbstractExcitation]]) -> Optional[AbstractExcitation]:
    """The sum of excitations of one mesh (None entries dropped; None if all are None; a
    single one is returned as is; sums are flattened, order kept). Their lookups must
    agree."""
    parts = tuple(p for p in excitations if p is not None)
    for p in parts:
        if not isinstance(p, AbstractExcitation):
            raise ValueError(f"an excitation must be an AbstractExcitation, got {type(p).__name__}")
    if not parts:
        return None
    if len(parts) == 1:
        return parts[0]
    lookups = {p.lookup for p in parts}
    if len(lookups) > 1:
        raise ValueError(f"excitations looked up by different phases ({', '.join(sorted(lookups))}) cannot be summed; "
                         f"build them with the same lookup")
    flat = []
    for p in parts:
        flat.extend(p.parts if isinstance(p, SumExcitation) else (p,))
    return SumExcitation(parts=tuple(flat), lookup=lookups.pop())
