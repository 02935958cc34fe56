"""Modulation of a train's meshes: the eccentricity force of one stage and the
`excitations` of a simulator with profile errors, eccentricity and pitch deviations in
one call. The excitation types and the draws are `gearjax.mesh.modulation`'s (equations
and sources there); this module takes the train's mesh vectors and GMS from the layers
below it."""
from __future__ import annotations

import dataclasses
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from .. import _checks
from ..mesh.excitation_base import combine
from ..mesh.modulation import (PITCH_STREAM, Eccentricity, EccentricityForce, PitchErrorSpec, draw_pitch_deviations,
                               pitch_excitation, stage_lookup)
from ..mesh.gms import gms_cycle
from ..random import check_seed, draw_keys
from .assembly import mesh_vectors
from .simulate import Simulator
from .train import TrainConfig

__all__ = ["eccentricity_excitation", "modulated_excitations"]


def _stage_of(train, stage: int):
    if not isinstance(train, TrainConfig):
        raise ValueError(f"train must be a TrainConfig (gearjax.get_train), got {type(train).__name__}")
    _checks.integer("stage", stage, 0, len(train.stages) - 1)
    return train.stages[stage]


def eccentricity_excitation(train, eccentricity: Eccentricity, stage: int = 0, *, load_nm: Optional[float] = None,
                            n_phase: int = 512, lookup: Optional[str] = None) -> EccentricityForce:
    """The `EccentricityForce` of one stage of a train (validated).

    load_nm: the brake torque, required for a crowned mesh (its loaded GMS depends on it);
    n_phase: GMS points per mesh period (the Simulator's default 512); lookup: default
    the stage's deviation conventions' excitation phase (so that it adds to the stage's
    profile-error excitation; "nominal" on `bgu_spur_17_38`, as the group's model)."""
    if not isinstance(eccentricity, Eccentricity):
        raise ValueError(f"eccentricity must be an Eccentricity, got {type(eccentricity).__name__}")
    st = _stage_of(train, stage)
    _checks.integer("n_phase", n_phase, 16, 1_000_000)
    lookup = stage_lookup(st) if lookup is None else _checks.choice("lookup", lookup, ("mesh", "nominal"))
    p, g = train.mesh_wheels()[stage]
    sense = 1.0 if stage == 0 else -1.0          # the driver's sense of rotation (assembly.assemble)
    h0, _ = mesh_vectors(train.dof_names, p, g, st.geometry.to_runtime(), sense)
    names = train.dof_names
    hx = np.array([h0[names.index(f"x_{p}")], h0[names.index(f"x_{g}")]])
    hy = np.array([h0[names.index(f"y_{p}")], h0[names.index(f"y_{g}")]])
    geo = st.geometry
    if geo.crowning_um > 0:
        if load_nm is None:
            raise ValueError("load_nm is required: the stage is crowned, so its GMS depends on the load")
        _, k = gms_cycle(geo, st.gms, n_phase, load_nm=load_nm)
    else:
        _, k = gms_cycle(geo, st.gms, n_phase)
    e = eccentricity
    return EccentricityForce(gms=jnp.asarray(k), e_m=jnp.asarray([e.pinion_eccentricity_um, e.gear_eccentricity_um]) * 1e-6,
                             phase=jnp.deg2rad(jnp.asarray([e.pinion_phase_deg, e.gear_phase_deg])),
                             hx=jnp.asarray(hx), hy=jnp.asarray(hy), teeth=(geo.teeth_pinion, geo.teeth_gear),
                             lookup=lookup)


def modulated_excitations(sim, draws: int = 1, *, spec=None, eccentricity: Optional[Eccentricity] = None,
                          pitch: Optional[PitchErrorSpec] = None, seed: int = 0, load_nm: Optional[float] = None,
                          stage: int = 0, base: Optional[tuple] = None):
    """The `excitations` argument of `sim.simulate(speed, load, draws=draws, excitations=...)`
    with profile errors (spec: `ProfileErrorSpec`, drawn exactly as `sim.simulate(spec=...,
    seed=...)` draws them; or base: given batched excitations, one per stage, e.g.
    `excitation.train_excitations` of explicit deviations), eccentricity and pitch
    deviations (on stage `stage`; pitch draw i uses fold_in(fold_in(key(seed), i),
    PITCH_STREAM)). One batched excitation per stage (leading axis draws), None for a
    stage with nothing; None when nothing at all."""
    if not isinstance(sim, Simulator):
        raise ValueError(f"sim must be a Simulator, got {type(sim).__name__}")
    draws = _checks.integer("draws", draws, 1, 1_000_000)
    check_seed(seed)
    if eccentricity is not None and not isinstance(eccentricity, Eccentricity):
        raise ValueError(f"eccentricity must be an Eccentricity, got {type(eccentricity).__name__}")
    if pitch is not None and not isinstance(pitch, PitchErrorSpec):
        raise ValueError(f"pitch must be a PitchErrorSpec, got {type(pitch).__name__}")
    train = sim.train
    st = _stage_of(train, stage)
    keys = draw_keys(seed, np.arange(draws))
    if base is not None:
        if spec is not None:
            raise ValueError("give spec (random profile errors) or base (given excitations), not both")
        if not isinstance(base, (tuple, list)) or len(base) != len(train.stages):
            raise ValueError(f"base must be a tuple of {len(train.stages)} excitations (one per stage, None allowed)")
        base = tuple(base)
    else:
        base = sim.draw_excitations(keys, spec) if spec is not None else None
        base = tuple(base) if base is not None else (None,) * len(train.stages)
    lookup = base[stage].lookup if base[stage] is not None else None
    extra = []
    if eccentricity is not None and not eccentricity.is_zero:
        ecc = eccentricity_excitation(train, eccentricity, stage, load_nm=load_nm,
                                      lookup=lookup)
        extra.append(jax.tree_util.tree_map(lambda v: jnp.broadcast_to(v, (draws,) + jnp.shape(v)), ecc))
    if pitch is not None:
        pkeys = jax.vmap(lambda k: jax.random.fold_in(k, PITCH_STREAM))(keys)
        P, G = jax.vmap(lambda k: draw_pitch_deviations(k, st.geometry, pitch))(pkeys)
        if float(jnp.max(jnp.abs(P))) > 0 or float(jnp.max(jnp.abs(G))) > 0:
            conv = st.deviations
            if lookup is not None and conv is not None and conv.excitation_phase != lookup:
                conv = dataclasses.replace(conv, excitation_phase=lookup)
            extra.append(pitch_excitation(st.geometry, P, G, st.gms, conv))
    out = list(base)
    out[stage] = combine((base[stage], *extra))
    if all(e is None for e in out):
        return None
    return tuple(out)
