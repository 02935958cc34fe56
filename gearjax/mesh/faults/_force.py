"""The faults' displacement force as an excitation: `FaultForce` (tabulated over the fault
period, looked up by the mesh or the nominal phase) and `fault_force` (that of a
`FaultyGMS`, optionally summed with the profile errors' excitation by `combine`).
"""
from __future__ import annotations

import dataclasses
import typing
from typing import Optional

import equinox as eqx
import jax.numpy as jnp

from ... import _checks
from ..excitation_base import LOOKUPS, AbstractExcitation, combine, periodic_lookup
from ._gms import FaultyGMS


@typing.final
class FaultForce(AbstractExcitation):
    """The faults' displacement force [N] tabulated over the fault period (n_per_mesh
    points per mesh period), looked up by the mesh phase or the nominal one (`lookup`)."""

    values: jnp.ndarray
    n_per_mesh: int = eqx.field(static=True)
    lookup: str = eqx.field(static=True, default="mesh")

    @property
    def hunting_period(self) -> int:
        """The fault period [mesh periods]."""
        return self.values.shape[-1] // self.n_per_mesh

    @property
    def pair_curves(self) -> bool:
        return False

    def with_other(self, other: Optional[AbstractExcitation]) -> AbstractExcitation:
        """This force plus another excitation (`combine`), both looked up by that one's phase."""
        if other is None:
            return self
        return combine((dataclasses.replace(self, lookup=other.lookup), other))

    def force(self, tau):
        return periodic_lookup(self.values, tau, self.n_per_mesh)


def fault_force(fg: FaultyGMS, other: Optional[AbstractExcitation] = None,
                lookup: str = "mesh") -> Optional[AbstractExcitation]:
    """The displacement force of a `FaultyGMS` as an excitation (None when it is zero and
    there is no other excitation; with one, their sum, `combine`). lookup: the phase it is
    looked up by, "mesh" (the mesh phase of the stiffness: the deviation moves with the
    tooth) or "nominal" (the nominal phase of the motor angle: the group's model's
    convention, the stage's `DeviationConventions.excitation_phase`); an `other`
    excitation must use the same."""
    _checks.choice("lookup", lookup, LOOKUPS)
    if other is not None and other.lookup != lookup:
        raise ValueError(f"lookup = {lookup!r}: the other excitation is looked up by "
                         f"{other.lookup!r}; give both the same phase")
    if other is None and not bool(jnp.any(fg.force != 0)):
        return None
    return combine((FaultForce(values=fg.force, n_per_mesh=fg.n_per_mesh, lookup=lookup), other))
