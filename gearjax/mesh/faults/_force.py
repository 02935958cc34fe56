"""The faults' displacement force as an excitation: `FaultForce` (tabulated over the fault
period, looked up by the mesh or the nominal phase, optionally summed with the profile
errors' excitation) and `fault_force` (that of a `FaultyGMS`).
"""
from __future__ import annotations

from typing import Optional

import equinox as eqx
import jax.numpy as jnp

from ... import _checks
from ._gms import FaultyGMS


class FaultForce(eqx.Module):
    """The faults' displacement force [N] tabulated over the fault period, looked up by
    the mesh phase (a `PeriodicForce`-like excitation for `OdeModel`), optionally summed
    with another excitation `other` (profile errors) looked up by the same phase."""

    values: jnp.ndarray
    n_per_mesh: int = eqx.field(static=True)
    other: Optional[object] = None
    lookup: str = eqx.field(static=True, default="mesh")

    def with_other(self, other) -> "FaultForce":
        """This force plus another excitation (looked up by that one's phase)."""
        if other is None:
            return self
        return FaultForce(values=self.values, n_per_mesh=self.n_per_mesh, other=other,
                          lookup=getattr(other, "lookup", "mesh"))

    def force(self, tau):
        from ..._interp import periodic_interp

        f = periodic_interp(self.values, tau * self.n_per_mesh)
        return f if self.other is None else f + self.other.force(tau)


def fault_force(fg: FaultyGMS, other=None, lookup: str = "mesh") -> Optional[FaultForce]:
    """The displacement force of a `FaultyGMS` as an excitation (None when it is zero and
    there is no other excitation). lookup: the phase it is looked up by, "mesh" (the
    mesh phase of the stiffness: the deviation moves with the tooth) or "nominal" (the
    nominal phase of the motor angle: the group's model's convention, the stage's
    `DeviationConventions.excitation_phase`); an `other` excitation must use the same."""
    _checks.choice("lookup", lookup, ("mesh", "nominal"))
    if other is not None and getattr(other, "lookup", "mesh") != lookup:
        raise ValueError(f"lookup = {lookup!r}: the other excitation is looked up by "
                         f"{getattr(other, 'lookup', 'mesh')!r}; give both the same phase")
    if other is None and not bool(jnp.any(fg.force != 0)):
        return None
    return FaultForce(values=fg.force, n_per_mesh=fg.n_per_mesh, other=other, lookup=lookup)
