"""`per_slice_error_map`: the profile errors at every slice of one tooth pair while it
passes the mesh (Fig. 10)."""
from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from ..deviations import ProfileErrors, e_wheel, profile_coordinates
from ..stiffness import GMSOptions
from ._quadrature import _check_size, _lag, _static_geometry


class ErrorMap(NamedTuple):
    """Per-slice profile errors over one pass of a pair through the mesh (Fig. 10).

    lam_lead: (n_lead,) leading-slice position; mesh_periods: lam_lead * eps_alpha;
    z_mm: (n_slices,) axial slice centres from the leading face end [mm];
    e_pinion, e_gear: (n_lead, n_slices) [m], NaN where the slice is out of contact.
    """

    lam_lead: jax.Array
    mesh_periods: jax.Array
    z_mm: jax.Array
    e_pinion: jax.Array
    e_gear: jax.Array


def per_slice_error_map(geometry, errors: ProfileErrors, options: GMSOptions = GMSOptions(),
                        tooth_p: int = 0, tooth_g: int = 0, n_lead: int = 200,
                        n_slices: int = 60) -> ErrorMap:
    """Errors of pinion tooth `tooth_p` and gear tooth `tooth_g` at each slice (slice at
    axial fraction zeta sits at lam = lam_lead - zeta r) while the pair passes the mesh."""
    _check_size("n_lead", n_lead, 2, 1_000_000)
    _check_size("n_slices", n_slices, 1, 100_000)
    pair, _, _, _ = _static_geometry(geometry, options)
    for name, t, z in (("tooth_p", tooth_p, errors.pinion.z), ("tooth_g", tooth_g, errors.gear.z)):
        if isinstance(t, bool) or not isinstance(t, int) or not 0 <= t < z:
            raise ValueError(f"{name} = {t!r} is outside its valid range [0, {z - 1}]")
    return _error_map(pair, errors, options.path, tooth_p, tooth_g, n_lead, n_slices)


@eqx.filter_jit
def _error_map(pair, errors, path, tooth_p, tooth_g, n_lead, n_slices):
    r = _lag(pair)
    lam_lead = jnp.linspace(0.0, 1.0, n_lead) * (1.0 + r)
    zeta = (jnp.arange(n_slices) + 0.5) / n_slices
    lam = lam_lead[:, None] - zeta[None, :] * r
    inside = (lam >= 0.0) & (lam <= 1.0)
    ds_p, ds_g = profile_coordinates(pair, jnp.clip(lam, 0.0, 1.0), path)
    e_p = jnp.where(inside, e_wheel(errors, "pinion", tooth_p, ds_p), jnp.nan)
    e_g = jnp.where(inside, e_wheel(errors, "gear", tooth_g, ds_g), jnp.nan)
    return ErrorMap(lam_lead=lam_lead, mesh_periods=lam_lead * pair.eps_alpha,
                    z_mm=zeta * pair.width * 1e3, e_pinion=e_p, e_gear=e_g)
