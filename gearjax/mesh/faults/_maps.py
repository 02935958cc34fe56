"""Maps of the faulted slices (`fault_slice_maps`, `FaultSliceMap`): for each faulted tooth,
the strips' stiffness ratio to the healthy one and the profile deviation at the contact
while its pair passes the mesh (the figures of `gearjax errors --fault` and `gearjax gms
--fault`, `gearjax.plots.faults`).
"""
from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp

from ... import _checks
from ..geometry import GearPairConfig
from ..stiffness import GMSOptions
from ._sections import _check_sizes, _healthy_compliances, _pair_strips, fault_tables
from ._specs import _by_tooth, check_faults, fault_spec


class FaultSliceMap(eqx.Module):
    """The faulted slices of one faulted tooth while its pair passes the mesh (the mate
    healthy): mesh_periods (n_lead,) since the pair engaged, z_mm (n_s,) strip centres
    from the face end that enters contact first, ratio (n_lead, n_s) faulty / healthy
    strip stiffness, deviation_um (n_lead, n_s) the fault's profile deviation at the
    contact [um] (kept-contact recesses, negative; 0 elsewhere). NaN where the strip is
    out of contact (both) or carries nothing (deviation)."""

    mesh_periods: jnp.ndarray
    z_mm: jnp.ndarray
    ratio: jnp.ndarray
    deviation_um: jnp.ndarray
    wheel: str = eqx.field(static=True)
    tooth: int = eqx.field(static=True)
    label: str = eqx.field(static=True)


def fault_slice_maps(cfg: GearPairConfig, faults, options: GMSOptions = GMSOptions(), n_lead: int = 200,
                     n_strips: int = 60, n_fine: int = 1025) -> tuple:
    """One `FaultSliceMap` per faulted tooth (the slices each fault changes, for the
    figures of `gearjax errors --fault` and `gearjax gms --fault`). Strip k sits at
    lam = lam_lead - r z_k / W (r = eps_beta / eps_alpha), as in `faulty_gms_at`."""
    faults = check_faults(cfg, faults)
    options.check_against(cfg)
    _checks.integer("n_lead", n_lead, 2, 1_000_000)
    _check_sizes(16, n_fine, n_strips)
    pair = cfg.to_runtime()
    return tuple(_slice_map(pair, tuple(fs), wheel, tooth, options, n_lead, n_strips, n_fine)
                 for (wheel, tooth), fs in _by_tooth(faults).items())


@functools.partial(jax.jit, static_argnums=(1, 2, 3, 4, 5, 6, 7))
def _slice_map(pair, fs, wheel, tooth, options, n_lead, n_strips, n_fine):
    lam_grid, c_h = _healthy_compliances(pair, options, n_fine)
    r = pair.eps_beta / pair.eps_alpha
    lam_lead = jnp.linspace(0.0, 1.0, n_lead) * (1.0 + r)
    tab = fault_tables(pair, fs, wheel, options, n_fine, n_strips)
    lam_s = lam_lead[:, None] - r * tab.z / pair.width
    k, ke, kh = _pair_strips(pair, options, lam_grid, c_h, tab if wheel == "pinion" else None,
                             tab if wheel == "gear" else None, lam_s)
    inside = (lam_s >= 0.0) & (lam_s <= 1.0)
    ratio = jnp.where(inside & (kh > 0), k / jnp.where(kh > 0, kh, 1.0), jnp.nan)
    carries = inside & (k > 1e-9 * jnp.max(kh))
    dev = jnp.where(carries, ke / jnp.where(carries, k, 1.0) * 1e6, jnp.nan)
    return FaultSliceMap(mesh_periods=lam_lead * pair.eps_alpha, z_mm=tab.z * 1e3, ratio=ratio,
                         deviation_um=dev, wheel=wheel, tooth=tooth,
                         label="; ".join(fault_spec(f) for f in fs))
