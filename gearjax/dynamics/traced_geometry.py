"""A stage's geometry as traced parameters: the assembled system and the profile-error
excitation as functions of module, helix angle, face width, pressure angle and tip relief,
for exact gradients through the GMS, the assembly, the
modes and the solver.

`with_geometry(system, train, stage, **values)` replaces, in an assembled `System`, what
the stage's geometry sets: the GMS table (`gms_table` of the traced `GearPair`, smooth
mode: the potential-energy integrals per unit width, Cohen et al. 2024 Eqs. 6-11, as
cell means by default, which move continuously with the contact boundaries), the mesh
vectors h0, h1 and E[z^2] = W^2 / 12 (`assembly.mesh_vectors`), and the two wheels' disc
masses and inertias (`GearPair.wheel`); then the modes and the damping are recomputed
(`with_damping`). `geometry_excitations(train, keys, spec, stage, **values)` is the stage's
batched profile-error excitation with the quadrature of the traced pair (`excitation_
quadrature`, Eq. 14 weighted by the slice stiffnesses), the draws' tolerances those of the
nominal geometry (DIN 3962 / ISO 1328 classes are steps in module and diameter: locally
constant). Static (from the nominal geometry): tooth counts, the number of pairs in
contact, the table sizes. Paper (slice) mode is refused: its slice count floor(W / W_s) is
a step function of the width. Values in the names' units (mm, deg, um).
"""
from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp

from .assembly import System, mesh_vectors, with_damping
from .train import WHEEL_DOFS, TrainConfig

__all__ = ["GEOMETRY_PARAMS", "traced_pair", "with_geometry", "geometry_excitations"]

#: traced parameter -> (GearPair field, factor to SI)
GEOMETRY_PARAMS = {"module_mm": ("m_n", 1e-3), "helix_angle_deg": ("beta", math.pi / 180.0),
                   "face_width_mm": ("width", 1e-3), "pressure_angle_deg": ("alpha_n", math.pi / 180.0),
                   "tip_relief_length_mm": ("relief_length", 1e-3), "tip_relief_depth_um": ("relief_depth", 1e-6)}


def _check(train: TrainConfig, stage: int, values: dict):
    if not 0 <= stage < len(train.stages):
        raise ValueError(f"stage = {stage} is outside its valid range [0, {len(train.stages) - 1}]")
    st = train.stages[stage]
    for k in values:
        if k not in GEOMETRY_PARAMS:
            raise ValueError(f"{k}: not a traced geometry parameter; valid: {', '.join(GEOMETRY_PARAMS)}")
    if st.gms.mode != "smooth":
        raise ValueError(f"stage {stage}: GMS mode {st.gms.mode!r}; geometry gradients need mode 'smooth' (the "
                         f"paper mode's slice count is a step function of the face width)")
    if st.geometry.crowning_um > 0:
        raise ValueError(f"stage {stage}: a crowned mesh's loaded GMS is solved on the host; not traceable")
    if ("tip_relief_length_mm" in values or "tip_relief_depth_um" in values) and not st.geometry.tip_relief:
        raise ValueError(f"stage {stage}: tip_relief is off; switch it on to trace its length and depth")
    return st


def _n_pairs(cfg) -> int:
    """Pairs in contact of the nominal geometry (static; evaluated on the host even under jit)."""
    from ..mesh.stiffness import default_n_pairs

    with jax.ensure_compile_time_eval():
        return default_n_pairs(float(cfg.to_runtime().eps_gamma)) + 1


def traced_pair(cfg, **values):
    """The runtime `GearPair` of a `GearPairConfig` with the given (traced) values."""
    pair = cfg.to_runtime()
    for k, v in values.items():
        field, f = GEOMETRY_PARAMS[k]
        pair = eqx.tree_at(lambda p, n=field: getattr(p, n), pair, jnp.asarray(v, jnp.float64) * f)
    return pair


def with_geometry(system: System, train: TrainConfig, stage: int = 0, zeta=None, **values) -> System:
    """The assembled `system` of `train` with stage `stage`'s geometry values traced
    (module doc); zeta: as `with_damping` (default the rig's)."""
    from ..mesh.stiffness import gms_table, stiffness_table

    st = _check(train, stage, values)
    m = system.meshes[stage]
    if m.n_periods != 1:
        raise ValueError(f"stage {stage}: a faulted mesh's table is not traced here")
    pair = traced_pair(st.geometry, **values)
    n_pairs = _n_pairs(st.geometry)
    gms = gms_table(pair, stiffness_table(pair, st.gms), m.gms.shape[-1], st.gms, n_pairs, None)
    p, g = train.mesh_wheels()[stage]
    h0, h1 = mesh_vectors(system.dof_names, p, g, pair, m.phase_sign)
    mesh = eqx.tree_at(lambda x: (x.h0, x.h1, x.ez2, x.gms), m, (h0, h1, pair.width ** 2 / 12.0, gms))
    mass = system.mass
    for w, which in ((p, "pinion"), (g, "gear")):
        wp = pair.wheel(which)
        for d, v in zip(WHEEL_DOFS, (wp.mass, wp.mass, wp.mass, wp.polar_inertia, wp.tilt_inertia, wp.tilt_inertia)):
            mass = mass.at[system.dof_names.index(f"{d}_{w}")].set(v)
    meshes = tuple(mesh if j == stage else x for j, x in enumerate(system.meshes))
    system = eqx.tree_at(lambda s: (s.mass, s.meshes), system, (mass, meshes))
    return with_damping(system, train.rig, zeta)


def geometry_excitations(train: TrainConfig, keys, spec, stage: int = 0, **values):
    """The stage's batched profile-error excitation (`MeshExcitation`, leading axis = keys)
    with its geometry values traced (module doc); keys: the draws' keys, stage j folded in
    as `Simulator.draw_excitations` does. Analytic (physical) deviation conventions only."""
    import dataclasses

    from ..mesh.deviations import draw_with_args, profile_draw_args
    from ..mesh.excitation import build_excitation, excitation_quadrature
    from ..mesh.stiffness import stiffness_table
    from ..random import stage_keys

    st = _check(train, stage, values)
    spec = spec if spec.conventions is not None else dataclasses.replace(spec, conventions=st.deviations)
    if not spec.conventions.analytic:
        raise ValueError(f"stage {stage}: deviation conventions on a {spec.conventions.grid!r} grid are not traced "
                         f"(physical conventions only)")
    cfg = st.geometry
    pair = traced_pair(cfg, **values)
    n_pairs = _n_pairs(cfg)
    quad = excitation_quadrature(pair, stiffness_table(pair, st.gms), st.gms, None, 256, None, spec.n_profile,
                                 n_pairs, cfg.helix_angle_deg == 0.0)
    args = profile_draw_args(cfg, spec)
    lookup = spec.conventions.excitation_phase
    return jax.vmap(lambda k: build_excitation(quad, draw_with_args(k, args, spec), lookup))(stage_keys(keys, stage))
