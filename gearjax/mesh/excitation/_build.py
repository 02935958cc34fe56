"""From a geometry and deviations (or draws) to `MeshExcitation`s: the quadrature of a
geometry for given conventions, one excitation, a batch of draws, a train's stage."""
from __future__ import annotations

from typing import Optional

import equinox as eqx
import jax

from ... import _checks
from ..deviations import (DeviationConventions, ProfileErrors, ProfileErrorSpec, ToothDeviations, _geometry_numbers,
                          draw_with_args, profile_draw_args)
from ..excitation_base import LOOKUPS
from ..geometry import GearPairConfig
from ..stiffness import GMSOptions, StiffnessTable
from ._deviation_quadrature import DeviationQuadrature, apply_deviations, deviation_quadrature_for
from ._force import MeshExcitation
from ._quadrature import (ExcitationQuadrature, _check_size, _static_geometry, apply_quadrature, excitation_quadrature,
                          table_for)


_quad_jit = eqx.filter_jit(excitation_quadrature)


def quadrature_for(geometry, options: GMSOptions = GMSOptions(), *, table: Optional[StiffnessTable] = None,
                   n_lead: Optional[int] = None, n_fine: Optional[int] = None, n_profile: int = 100,
                   n_sine: Optional[int] = None, conventions: Optional[DeviationConventions] = None):
    """The draw-independent quadrature of a geometry (compute once, reuse for every draw).
    geometry: `GearPairConfig` (validated against options) or concrete `GearPair`.

    conventions: `DeviationConventions` of the draws (default physical): with the
    analytic ones (roll grid, linear) an `ExcitationQuadrature`, otherwise a
    `DeviationQuadrature` on the conventions' grid with n_profile rows. n_lead: lam_lead
    points (default 256, or `default_n_lead(n_profile)` for rows)."""
    _check_size("n_lead", n_lead, 8, 1_000_000, optional=True)
    _check_size("n_fine", n_fine, 8, 100_000, optional=True)
    _check_size("n_sine", n_sine, 8, 100_000, optional=True)
    _check_size("n_profile", n_profile, 2, 100_000)
    conventions = _conventions(conventions)
    if not conventions.analytic:
        return deviation_quadrature_for(geometry, options, n_profile, conventions.grid, conventions.interpolation,
                                        table=table, n_lead=n_lead, n_fine=n_fine)
    n_lead = 256 if n_lead is None else n_lead
    pair, n_pairs, n_slices, spur = _static_geometry(geometry, options)
    if table is None:
        table = table_for(pair, options)
    return _quad_jit(pair, table, options, n_slices, n_lead, n_fine, n_profile, n_pairs, spur, n_sine)


def _conventions(conventions) -> DeviationConventions:
    if conventions is None:
        return DeviationConventions()
    if not isinstance(conventions, DeviationConventions):
        raise ValueError(f"conventions must be a DeviationConventions, got {type(conventions).__name__}")
    return conventions


@eqx.filter_jit
def build_excitation(quad, errors, lookup: str = "mesh") -> MeshExcitation:
    """`MeshExcitation` of one draw (jitted; vmappable over errors): an
    `ExcitationQuadrature` with `ProfileErrors`, or a `DeviationQuadrature` with
    `ProfileErrors` or `ToothDeviations`. lookup: "mesh" or "nominal" (module doc)."""
    if lookup not in LOOKUPS:
        raise ValueError(f"lookup = {lookup!r} is not one of: {', '.join(LOOKUPS)}")
    if isinstance(quad, DeviationQuadrature):
        P, G = apply_deviations(quad, errors)
    else:
        if not isinstance(errors, ProfileErrors):
            raise ValueError(f"an ExcitationQuadrature takes ProfileErrors, got {type(errors).__name__}; "
                             f"use deviation_excitation for ToothDeviations")
        P, G = apply_quadrature(quad, errors)
    return MeshExcitation(P=P, G=G, lam_max=quad.lam_max, eps_alpha=quad.eps_alpha, n_pairs=quad.n_pairs,
                          lookup=lookup)


def deviation_excitation(geometry, deviations: ToothDeviations, options: GMSOptions = GMSOptions(),
                         conventions: Optional[DeviationConventions] = None, *,
                         table: Optional[StiffnessTable] = None, n_lead: Optional[int] = None,
                         n_fine: Optional[int] = None) -> MeshExcitation:
    """`MeshExcitation` of explicit per-tooth deviations (measured, or a reference replay).

    deviations: `ToothDeviations` (`tooth_deviations`, `load_deviations`); batched
    (leading axis B) gives a batched excitation, ready for
    `Simulator.simulate(speed, load, draws=B, excitations=(exc,))` (one per stage).
    conventions: their `interpolation` and `excitation_phase` apply (the rows' own
    coordinate replaces `grid`); default physical; `deviation_conventions_for(preset)`
    for a preset's. n_lead: points of the lam_lead tables (default `default_n_lead`).
    Validated before any computation (tooth counts against the geometry).
    """
    if not isinstance(deviations, ToothDeviations):
        raise ValueError(f"deviations must be ToothDeviations (tooth_deviations / load_deviations), "
                         f"got {type(deviations).__name__}")
    conventions = _conventions(conventions)
    z_p, z_g, *_ = _geometry_numbers(geometry.to_runtime() if isinstance(geometry, GearPairConfig) else geometry)
    if (deviations.z_p, deviations.z_g) != (z_p, z_g):
        raise ValueError(f"deviations have {deviations.z_p}/{deviations.z_g} teeth (columns); the geometry has "
                         f"{z_p}/{z_g}")
    if len(deviations.batch_shape) > 1:
        raise ValueError(f"deviations: at most one batch axis, got batch shape {deviations.batch_shape}")
    dq = deviation_quadrature_for(geometry, options, deviations.n_points, deviations.coordinate,
                                  conventions.interpolation, table=table, n_lead=n_lead, n_fine=n_fine)
    lookup = conventions.excitation_phase
    if deviations.batch_shape:
        return _dev_batch(dq, deviations, lookup)
    return build_excitation(dq, deviations, lookup)


@eqx.filter_jit
def _dev_batch(dq, deviations, lookup):
    return jax.vmap(lambda d: build_excitation(dq, d, lookup))(deviations)


def train_excitations(train, deviations: ToothDeviations, conventions: Optional[DeviationConventions] = None,
                      stage: int = 0) -> tuple:
    """The `excitations` argument of `Simulator.simulate` / `run_batch` for explicit
    deviations on one stage of a train: a tuple with one entry per stage, the given stage's
    batched `MeshExcitation` (leading axis B = the deviations' batch, 1 if unbatched), None
    (ideal) for the others. `Simulator.simulate(speed, load, draws=B, excitations=...)`."""
    stages = getattr(train, "stages", None)
    if stages is None:
        raise ValueError(f"train must be a TrainConfig, got {type(train).__name__}")
    _checks.integer("stage", stage, 0, len(stages) - 1)
    st = stages[stage]
    exc = deviation_excitation(st.geometry, deviations, st.gms, conventions)
    if not deviations.batch_shape:
        exc = jax.tree_util.tree_map(lambda v: v[None], exc)
    return tuple(exc if j == stage else None for j in range(len(stages)))


def mesh_excitation(geometry, errors: ProfileErrors, options: GMSOptions = GMSOptions(), *,
                    table: Optional[StiffnessTable] = None, n_lead: Optional[int] = None,
                    n_fine: Optional[int] = None, n_sine: Optional[int] = None,
                    conventions: Optional[DeviationConventions] = None) -> MeshExcitation:
    """`MeshExcitation` of one draw of errors (quadrature + build; for many draws of one
    geometry call `quadrature_for` once and `build_excitation` per draw).

    table: precomputed k'(lam) table (default: computed for options).
    n_lead: points of the lam_lead grid over [0, 1 + r] (default as `quadrature_for`); n_fine: points of the fine
    quadrature grid over [0, 1] of smooth mode (default 8 (n_table - 1) + 1); n_sine: that
    of the sine term (default 2 (n_table - 1) + 1); conventions: `DeviationConventions`
    (default physical).
    """
    conventions = _conventions(conventions)
    quad = quadrature_for(geometry, options, table=table, n_lead=n_lead, n_fine=n_fine,
                          n_profile=errors.pinion.random.shape[-1], n_sine=n_sine, conventions=conventions)
    return build_excitation(quad, errors, conventions.excitation_phase)


@eqx.filter_jit
def _batch(keys, args, spec, quad, lookup):
    # args: `profile_draw_args` (hashable numbers, not the GearPairConfig: geometries of
    # the same tolerance classes and quadrature sizes share one compile)
    def one(k):
        return build_excitation(quad, draw_with_args(k, args, spec), lookup)

    return jax.vmap(one)(keys)


def draw_excitations(keys, geometry: GearPairConfig, spec: ProfileErrorSpec = ProfileErrorSpec(),
                     options: GMSOptions = GMSOptions(), *, quad=None,
                     n_lead: Optional[int] = None, n_fine: Optional[int] = None,
                     n_sine: Optional[int] = None) -> MeshExcitation:
    """Draw errors and tabulate excitations for a batch of keys (shape (B,) typed keys or
    (B, 2) uint32): a batched `MeshExcitation` (leading axis B; jax.vmap its .force).

    The draws follow `spec.conventions`: with the analytic (physical) ones the given
    `ExcitationQuadrature` is used; otherwise each draw is sampled at the rows of the
    conventions' grid (as the group's model builds its matrices) and a cached
    `DeviationQuadrature` replaces a `quad` that does not fit. n_lead: default 256
    (analytic) or `default_n_lead(spec.n_profile)` (rows)."""
    if not isinstance(geometry, GearPairConfig):
        raise ValueError(f"geometry must be a GearPairConfig, got {type(geometry).__name__}")
    if not isinstance(spec, ProfileErrorSpec):
        raise ValueError(f"spec must be a ProfileErrorSpec, got {type(spec).__name__}")
    conv = _conventions(spec.conventions)
    if conv.analytic:
        if not isinstance(quad, ExcitationQuadrature):
            quad = quadrature_for(geometry, options, n_lead=n_lead, n_fine=n_fine, n_profile=spec.n_profile,
                                  n_sine=n_sine)
    elif not (isinstance(quad, DeviationQuadrature) and quad.coordinate == conv.grid
              and quad.interpolation == conv.interpolation and quad.n_points == spec.n_profile):
        quad = deviation_quadrature_for(geometry, options, spec.n_profile, conv.grid, conv.interpolation,
                                        n_lead=n_lead, n_fine=n_fine)
    return _batch(keys, profile_draw_args(geometry, spec), spec, quad, conv.excitation_phase)
