"""Where a contact sits on each wheel's profile: the normalised roll coordinate (Eqs.
15-16) of a path position, and the rows of an explicit deviation matrix in each
coordinate."""
from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ... import _checks
from ..geometry import GearPair
from ._spec import PROFILE_COORDINATES


def profile_coordinates(pair: GearPair, lam, path: str = "line_of_action"):
    """Eqs. 15-16 on both wheels: (ds_pinion, ds_gear) at path positions lam in [0, 1].

    lam = 0 is the pinion ICP (gear tip), lam = 1 the pinion tip (gear ICP), so ds_gear
    runs the opposite way (Fig. 10). With path "line_of_action" ds_pinion = lam and
    ds_gear = 1 - lam (to rounding); with "reference" the radii run linearly in lam.
    """
    if path not in ("line_of_action", "reference"):
        raise ValueError(f"path = {path!r} must be 'line_of_action' or 'reference'")
    return _profile_coordinates_jit(pair, jnp.asarray(lam, jnp.float64), path)


@eqx.filter_jit
def _profile_coordinates_jit(pair, lam, path):
    from ..stiffness import contact_radii

    r_p, r_g = contact_radii(pair, lam, path)
    p, g = pair.wheel("pinion"), pair.wheel("gear")
    s0, s1 = pair.roll_limits()                       # pinion roll at its ICP and at its tip
    L = pair.line_of_action_length
    s_p = jnp.sqrt(jnp.maximum(r_p**2 - p.r_base**2, 0.0))
    s_g = jnp.sqrt(jnp.maximum(r_g**2 - g.r_base**2, 0.0))
    sg_icp = L - s1                                   # gear ICP: where the pinion tip meets it
    sg_tip = jnp.sqrt(g.r_tip**2 - g.r_base**2)
    ds_p = (s_p - s0) / (s1 - s0)
    ds_g = (s_g - sg_icp) / (sg_tip - sg_icp)
    return jnp.clip(ds_p, 0.0, 1.0), jnp.clip(ds_g, 0.0, 1.0)


def _wheel_radii(pair: GearPair):
    """((r_icp, r_tip) pinion, (r_icp, r_tip) gear, (s_icp, s_tip) pinion, (s_icp, s_tip) gear) [m]."""
    p, g = pair.wheel("pinion"), pair.wheel("gear")
    s0, s1 = pair.roll_limits()
    L = pair.line_of_action_length
    sg0 = L - s1                                     # gear ICP: where the pinion tip meets it
    sg1 = jnp.sqrt(g.r_tip**2 - g.r_base**2)
    rp0 = jnp.sqrt(p.r_base**2 + s0**2)
    rg0 = jnp.sqrt(g.r_base**2 + sg0**2)
    return (rp0, p.r_tip), (rg0, g.r_tip), (s0, s1), (sg0, sg1)


def row_coordinates(pair: GearPair, which: str, n_points: int, coordinate: str):
    """Normalised roll coordinate ds (Eqs. 15-16) of each row of a wheel's deviation
    matrix, shape (n_points,): "roll" linspace(0, 1, n); "radius" rows uniform in radius
    from the ICP to the tip; "reference" the same rows, the gear's flipped (row 0 at its tip)."""
    _checks.choice("coordinate", coordinate, PROFILE_COORDINATES)
    _checks.choice("which", which, ("pinion", "gear"))
    _checks.integer("n_points", n_points, 2, 100_000)
    x = jnp.linspace(0.0, 1.0, n_points)
    if coordinate == "roll":
        return x
    (rp0, rp1), (rg0, rg1), (sp0, sp1), (sg0, sg1) = _wheel_radii(pair)
    w = pair.wheel(which)
    r0, r1, s0, s1 = (rp0, rp1, sp0, sp1) if which == "pinion" else (rg0, rg1, sg0, sg1)
    r = r0 + x * (r1 - r0)
    ds = jnp.clip((jnp.sqrt(jnp.maximum(r**2 - w.r_base**2, 0.0)) - s0) / (s1 - s0), 0.0, 1.0)
    if coordinate == "reference" and which == "gear":
        ds = ds[::-1]
    return ds


def row_positions(pair: GearPair, lam, coordinate: str, path: str = "line_of_action"):
    """(u_pinion, u_gear) in [0, 1]: where the contact at path position lam (0 = pinion
    ICP and gear tip, 1 = pinion tip and gear ICP) sits on each wheel's deviation rows, as
    a fraction of the row span (row index / (n_points - 1)).

    "roll": the roll coordinate ds of the contact point (Eqs. 15-16) on that wheel;
    "radius": (r - r_ICP) / (r_tip - r_ICP) of the contact radius (GMS `path`);
    "reference": lam on both wheels (the group's model places its rows uniformly in time
    over the pair's contact, the gear's matrix stored flipped)."""
    _checks.choice("coordinate", coordinate, PROFILE_COORDINATES)
    lam = jnp.asarray(lam, jnp.float64)
    if coordinate == "reference":
        u = jnp.clip(lam, 0.0, 1.0)
        return u, u
    if coordinate == "roll":
        return profile_coordinates(pair, lam, path)
    from ..stiffness import contact_radii

    r_p, r_g = contact_radii(pair, jnp.clip(lam, 0.0, 1.0), path)
    (rp0, rp1), (rg0, rg1), _, _ = _wheel_radii(pair)
    return (jnp.clip((r_p - rp0) / (rp1 - rp0), 0.0, 1.0), jnp.clip((r_g - rg0) / (rg1 - rg0), 0.0, 1.0))
