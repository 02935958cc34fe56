"""The GMS over one mesh cycle of a validated config (`gms_cycle`): the stiffness
table and GMS of `gearjax.mesh.stiffness` (Eqs. 5-13), loaded through
`gearjax.mesh.crowning` when the pair is crowned. Above both, so that neither imports
the other's caller."""
from __future__ import annotations

import math
from typing import Optional

import equinox as eqx
import jax.numpy as jnp

from .. import _checks
from .crowning import crowned_mesh, loaded_mesh
from .geometry import GearPairConfig
from .stiffness import (MAX_SLICE_EVALUATIONS, GMSOptions, default_n_pairs, gms_table, n_slices_for,
                        stiffness_table)

__all__ = ["gms_cycle"]


def gms_cycle(cfg: GearPairConfig, options: GMSOptions = GMSOptions(), n_points: int = 512,
              load_nm: Optional[float] = None):
    """GMS over one mesh cycle for a config: returns (tau (n,), gms (n,) [N/m]), the table
    the simulator uses (`gms_table`: cell means about tau in smooth mode by default).

    load_nm: torque on the driven gear [N m]; required when the pair is crowned
    (`crowning_um` > 0: the loaded GMS of `gearjax.mesh.crowning` then depends on the
    load, and is solved at the points tau, so a crowned table is point-sampled), ignored
    otherwise. Validates everything before any computation.
    """
    options.check_against(cfg)
    n_points = _checks.integer("n_points", n_points, 2, 10_000_000)
    crowned = cfg.crowning_um > 0
    if crowned:
        if load_nm is None:
            raise ValueError(f"load_nm is required: crowning_um = {cfg.crowning_um:g} makes the GMS depend on the load")
        load_nm = _checks.number("load_nm", load_nm, 0.0, 1e6, unit="N m")
        options = options.at_points()
    pair = cfg.to_runtime()
    n_pairs = default_n_pairs(float(pair.eps_gamma)) + 1
    n_slices = n_slices_for(cfg, options)
    if n_slices is not None and n_slices * n_points * n_pairs > MAX_SLICE_EVALUATIONS:
        lim = MAX_SLICE_EVALUATIONS / (n_points * n_pairs)
        raise ValueError(f"slice_width_um = {_checks.fmt(options.slice_width_um)} is outside its valid range "
                         f"[{cfg.face_width_mm * 1e3 / lim:.3g}, {cfg.face_width_mm * 1e3:g}] um for "
                         f"{n_points} points ({n_slices} slices would be evaluated per point and pair)")
    tau = jnp.arange(n_points) / n_points
    k = _gms_jit(pair, n_points, options, n_pairs, n_slices)
    if crowned:
        force = load_nm / (float(pair.wheel("gear").r_base) * math.cos(float(pair.beta_b)))
        cm = crowned_mesh(pair, _table_jit(pair, options), options, n_pairs, n_slices)
        k, _ = eqx.filter_jit(loaded_mesh)(cm, force, k)
    return tau, k


@eqx.filter_jit
def _table_jit(pair, options):
    return stiffness_table(pair, options)


@eqx.filter_jit
def _gms_jit(pair, n_points, options, n_pairs, n_slices):
    return gms_table(pair, stiffness_table(pair, options), n_points, options, n_pairs, n_slices)
