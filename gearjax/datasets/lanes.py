"""Per-sample inputs of a block of dataset samples (the spec's optional axes).

A block is `vmap_width` lanes (samples) of one (preset, grade, fault) group
(`gearjax.datasets.runner`); here each lane gets its own:

- profile errors of its grade (a random grade: one draw per distinct grade of the block,
  lanes selected; an ideal lane's force is zero);
- a fault: the group's solver is that of `Simulator(faults=[the fault at mid-range sizes])`
  (a fixed fault: exactly that path); random sizes add per-lane faulty GMS tables
  (`fault_axis.gms_tables`, a `BatchedGMS` over the fault period) and the fault's
  displacement force (the modal basis and damping stay those of the nominal sizes);
- eccentricity (`EccentricityForce` with per-lane amplitudes and phases) and pitch
  deviations (`draw_pitch_deviations` from fold_in(draw key, PITCH_STREAM), as
  `modulated_excitations`; f_pt_um scales a 1 um draw: the draw is homogeneous of degree
  one in (f_pt, F_p), F_p = 3 f_pt) on the first stage, summed with the profile errors and
  the fault force into one `PeriodicForce` over the hunting period (N_TABLE points per mesh);
- modal damping zeta (the solver rebuilt per lane with `with_damping`, under vmap);
- speed and load profiles (`profile_axis.operating_lanes`: one profile per lane, solver
  "etdrk4");
- rig stiffnesses (bearing, tilt) and random geometry (module, helix angle, face width):
  one assembled system per lane, built on the host (`assemble` of the train with the
  lane's `RigConfig` and geometry, as `Simulator` does) and stacked; the modal solver's modes aligned
  to the group's (`ModalSolver.aligned`), then `with_system` per lane under vmap (ETDRK4:
  `Simulator.with_system`, its propagators per lane); random geometry also gives each lane
  its GMS table (`BatchedGMS`) and its profile-error draw (`_lane_systems`, `_lane_forces`);
- after the simulation, the measurement chain (`MeasurementChain` with one resonance, the
  lane's parameters as `ChainParams`; noise from `noise_keys(seed, [g])` with the
  channel index folded in, as `MeasurementChain.apply_to_result`).
"""
from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .fault_axis import N_PHASE, gms_tables
from .profile_axis import operating_lanes
from .spec import CHAIN_KEYS, EXTRA_AXES, MODULATION_KEYS, RIG_KEYS, DatasetSpec

__all__ = ["uses_lanes", "run_block", "apply_chain", "check_fault_gms", "N_TABLE"]

N_TABLE = 1024               # points per mesh of the summed excitation table (a multiple of N_PHASE)
GEOMETRY_TABLE = 2048        # points per mesh of a random-geometry lane's profile-error table
_CACHE: dict = {}


def uses_lanes(spec: DatasetSpec) -> bool:
    """Whether the spec has any optional axis (else the runner's original path runs)."""
    from .axes import RandomAxis

    return (spec.faults is not None or isinstance(spec.grades, RandomAxis) or bool(spec.geometry_keys)
            or any(getattr(spec, k) is not None for k in EXTRA_AXES if k not in CHAIN_KEYS))


def _select(mask, a, b):
    """Lane-wise select of two batched pytrees (leading axis = lanes)."""
    return jax.tree_util.tree_map(lambda x, y: jnp.where(mask.reshape((-1,) + (1,) * (x.ndim - 1)), x, y), a, b)


def _profile(spec, sim, grades, keys):
    """Per-stage batched profile-error excitations for per-lane grades (None: all ideal)."""
    from ..mesh.deviations import ProfileErrorSpec

    out = None
    for gv in sorted(set(int(x) for x in grades)):
        e = sim.draw_excitations(keys, ProfileErrorSpec(grade=gv, source=spec.source))
        if e is None:
            continue
        m = jnp.asarray(np.asarray(grades) == gv)
        if bool(jnp.all(m)):
            return e
        out = tuple(x.scaled(m.astype(jnp.float64)) for x in e) if out is None else \
            tuple(_select(m, x, o) for x, o in zip(e, out))
    return out


def _lane(L, key, default=0.0):
    return jnp.asarray(np.asarray(L[key], np.float64)) if key in L else jnp.full(len(L["sample"]), default)


def _modulation(spec, sim, L, keys, lookup) -> list:
    """Batched eccentricity and pitch excitations of the first stage (lanes of L)."""
    from ..dynamics.modulated import eccentricity_excitation
    from ..mesh.modulation import (PITCH_STREAM, Eccentricity, EccentricityForce, PitchErrorSpec,
                                   draw_pitch_deviations, pitch_excitation)

    train, st = sim.train, sim.train.stages[0]
    W = len(L["sample"])
    parts = []
    if any(k in L for k in MODULATION_KEYS[:4]):
        nom = eccentricity_excitation(train, Eccentricity.both(1.0), 0, lookup=lookup)
        b = lambda v: jnp.broadcast_to(v, (W,) + v.shape)  # noqa: E731
        e_m = jnp.stack([_lane(L, "ecc_pinion_um"), _lane(L, "ecc_gear_um")], -1) * 1e-6
        ph = jnp.deg2rad(jnp.stack([_lane(L, "ecc_phase_pinion_deg"), _lane(L, "ecc_phase_gear_deg")], -1))
        parts.append(EccentricityForce(gms=b(nom.gms), e_m=e_m, phase=ph, hx=b(nom.hx), hy=b(nom.hy),
                                       teeth=nom.teeth, lookup=lookup))
    if "pitch_grade" in L or "f_pt_um" in L:
        pkeys = jax.vmap(lambda k: jax.random.fold_in(k, PITCH_STREAM))(keys)
        draw = lambda ps: jax.vmap(lambda k: draw_pitch_deviations(k, st.geometry, ps))(pkeys)  # noqa: E731
        if "f_pt_um" in L:
            P, G = draw(PitchErrorSpec(f_pt_um=1.0))
            s = _lane(L, "f_pt_um")[:, None]
            P, G = P * s, G * s
        else:
            P = G = None
            for gv in sorted(set(int(x) for x in L["pitch_grade"])):
                Pg, Gg = draw(PitchErrorSpec(grade=gv))
                m = jnp.asarray(np.asarray(L["pitch_grade"]) == gv)
                P, G = (Pg, Gg) if P is None else _select(m, (Pg, Gg), (P, G))
        parts.append(pitch_excitation(st.geometry, P, G, st.gms, st.deviations))
    return parts


@eqx.filter_jit
def _tabulated(exc, n_per_mesh: int, periods: int):
    """A batched excitation (leading axis: lanes) as batched `PeriodicForce` tables over
    `periods` mesh periods (`AbstractExcitation.tabulate`)."""
    return jax.vmap(lambda e: e.tabulate(n_per_mesh, periods))(exc)


def _fault_gms(spec, sim, entry, L, lookup: str = "mesh"):
    """(BatchedGMS of the first mesh, the fault's force as a batched PeriodicForce looked
    up by `lookup`, or None)."""
    from ..dynamics.modal import BatchedGMS
    from ..mesh.excitation_base import PeriodicForce

    st = sim.train.stages[0]
    vals = {k: np.asarray(L[f"fault_{k}"], np.float64) for k, _ in entry.random}
    g, f, P = gms_tables(st, entry, vals, len(L["sample"]))
    force = PeriodicForce(values=jnp.asarray(f), n_per_mesh=N_PHASE, lookup=lookup) if np.any(f != 0) else None
    return BatchedGMS.from_tables(g, n_periods=P), force


def run_block(spec: DatasetSpec, sim, solver, entry, L: dict, keys) -> np.ndarray:
    """Signals (W, channels, T) float64 of one block of lanes (labels L, draw keys)."""
    from ..mesh.excitation_base import combine
    from ..mesh.modulation import stage_lookup

    train = sim.train
    exc = _profile(spec, sim, L["grade"], keys)
    base = exc[0] if exc is not None else None
    lookup = base.lookup if base is not None else stage_lookup(train.stages[0])
    gms, fforce = None, None
    if entry is not None and entry.random:
        # random sizes: per-lane GMS tables and fault force (the simulator's and the
        # solver's own fault force, that of the nominal sizes, is left out)
        bg, fforce = _fault_gms(spec, sim, entry, L, lookup)
        gms = (bg,) + (None,) * (len(train.stages) - 1)
        solver = solver.with_fault_forces((None,) * len(train.stages))
    parts = _modulation(spec, sim, L, keys, lookup) + ([fforce] if fforce is not None else [])
    if parts:
        H = math.lcm(train.stages[0].geometry.teeth_pinion, train.stages[0].geometry.teeth_gear)
        total = _tabulated(combine(parts + [base]), N_TABLE, H)
        exc = (total,) + (tuple(exc[1:]) if exc is not None else (None,) * (len(train.stages) - 1))
    sp, ld = operating_lanes(spec, sim, L, keys)        # (W,) numbers, or lists of profiles (etdrk4)
    if any(k in L for k in RIG_KEYS) or spec.lane_geometry_keys:
        systems, lane_gms, lane_exc = _lane_systems(spec, sim, solver, entry, L, keys)
        if lane_exc is not None:           # random geometry: the first stage's errors of each lane's own
            exc = (lane_exc,) + (tuple(exc[1:]) if exc is not None else (None,) * (len(train.stages) - 1))
        if lane_gms is not None:
            gms = (lane_gms,) + (None,) * (len(train.stages) - 1)
        return np.asarray(_run_lanes(spec, sim, solver, systems, sp, ld, exc, gms))
    if "zeta" in L:
        return np.asarray(_run_lanes(spec, sim, solver, jnp.asarray(L["zeta"]), sp, ld, exc, gms))
    return np.asarray(solver.run_batch(sp, ld, exc, gms))


def _one(tree):
    return jax.tree_util.tree_map(lambda v: v[None], tree)


@eqx.filter_jit
def _damped(solver, rig, zeta, sp, ld, excs, gms, ev):
    """Each lane on the solver with its own modal damping (any method's `AbstractSolver`)."""
    def one(z, s, l, e, g):
        return solver.with_damping(z, rig)(_one(s), _one(l), _one(e), _one(g), ev)[0]
    return jax.vmap(one)(zeta, sp, ld, excs, gms)


@eqx.filter_jit
def _systems(solver, systems, sp, ld, excs, gms, ev):
    """Each lane on the solver with its own assembled system (any method's `AbstractSolver`)."""
    def one(system, s, l, e, g):
        return solver.with_system(system)(_one(s), _one(l), _one(e), _one(g), ev)[0]
    return jax.vmap(one)(systems, sp, ld, excs, gms)


def _run_lanes(spec, sim, solver, per_lane, sp, ld, exc, gms):
    """The block with something of its own per lane, vmapped: modal damping zeta (an array:
    the solver rebuilt per lane with `with_damping`) or assembled systems (a stacked
    `System`, `_lane_systems`: `with_system` per lane), on the spec's method's solver."""
    from ..dynamics.assembly import System
    from ..dynamics.modal import excitation_has_jumps
    from ..dynamics.speed import stack_profiles

    sp, ld = (stack_profiles(v) if isinstance(v, list) else v for v in (sp, ld))
    solver.check_inputs(sp, ld, exc)
    excs = tuple(exc) if exc is not None else None
    ev = tuple(excitation_has_jumps(e) for e in excs) if excs is not None else None
    if excs is not None:
        excs = solver.resolve_tables(excs)
    if isinstance(per_lane, System):
        return _systems(solver, per_lane, sp, ld, excs, gms, ev)
    return _damped(solver, sim.train.rig, per_lane, sp, ld, excs, gms, ev)


# ---------------------------------------------------------------------- rig per lane
def _lane_systems(spec, sim, solver, entry, L, keys):
    """Per-lane assemblies, host side: (systems stacked over the lanes, the first mesh's
    `BatchedGMS` or None, the first stage's profile-error excitation, batched, or None).
    Each lane's train is the group's with the lane's rig stiffnesses and random geometry,
    assembled as `Simulator` does (`assemble` with the group's fault; the propagators that
    ETDRK4 needs are computed per lane under vmap by `Simulator.with_system`), damped with
    the lane's zeta if the spec has it, and for the modal solver with its modes aligned to
    the solver's (`ModalSolver.aligned`). With random geometry each lane also gets its own
    GMS table and its own profile-error draw (`train_excitations` of its geometry and
    grade, the lane's key; `_lane_forces`)."""
    import dataclasses

    from ..dynamics.assembly import assemble, stage_faults, with_damping
    from ..dynamics.modal import BatchedGMS
    from ..dynamics.simulate import train_excitations
    from ..mesh.deviations import ProfileErrorSpec
    from .spec import _train

    fault = entry.fault() if entry is not None and not entry.healthy else None
    geo_keys = spec.lane_geometry_keys
    group = spec.geometry_of(int(L["sample"][0]))
    systems, tables, forces = [], [], []
    for i in range(len(L["sample"])):
        train = sim.train
        if geo_keys:
            train = _train(L["preset"][i], dict(group, **{k: float(L[k][i]) for k in geo_keys}))
        rig = sim.train.rig.replace(**{k: float(L[k][i]) for k in RIG_KEYS if k in L})
        train = dataclasses.replace(train, rig=rig)
        system = assemble(train, faults=stage_faults(train, None if fault is None else [fault]))  # as Simulator
        if "zeta" in L:
            system = with_damping(system, rig, float(L["zeta"][i]))
        system = solver.aligned(system)
        systems.append(system)
        if geo_keys:
            tables.append(np.asarray(system.meshes[0].gms))
            e = train_excitations(train, keys[i:i + 1], ProfileErrorSpec(grade=int(L["grade"][i]), source=spec.source),
                                  stages=(0,))
            forces.append(None if e is None else e[0])
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack([jnp.asarray(v, jnp.float64) for v in x]), *systems)
    if not geo_keys:
        return stacked, None, None
    gms = None           # ETDRK4 takes each lane's GMS from its system
    if spec.method == "modal":
        gms = BatchedGMS.from_tables(np.stack(tables), n_cells=max(1, len(solver.st.gms_cells[0])))
    return stacked, gms, _lane_forces(spec, solver, forces, sim.train.stages[0])


def _lane_forces(spec, solver, forces, stage):
    """The lanes' first-stage profile-error excitations (each batched, B = 1; None: ideal)
    as one batch: stacked as drawn where every lane's has the same shapes and the solver
    would use them as drawn (the modal solver's jump events of a spur pair; the ETDRK4
    solver's drawn curves), so a lane equals its own Simulator's run; otherwise (shapes
    differ, e.g. another slice count, or the modal solver tabulates them anyway) each
    tabulated over the hunting period at GEOMETRY_TABLE points per mesh (`ModalSolver`'s
    "auto" table: the same values it would use)."""
    from ..mesh.excitation_base import PeriodicForce
    from ..mesh.modulation import stage_lookup

    drawn = [f for f in forces if f is not None]
    if not drawn:
        return None
    as_drawn = spec.method != "modal" or solver.table_points((drawn[0],))[0] is None
    shapes = {(jax.tree_util.tree_structure(f), tuple(np.shape(x) for x in jax.tree_util.tree_leaves(f)))
              for f in drawn}
    if as_drawn and len(shapes) == 1:
        full = [f if f is not None else drawn[0].scaled(0.0) for f in forces]
        return jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *full)
    H = math.lcm(stage.geometry.teeth_pinion, stage.geometry.teeth_gear)
    vals = [np.zeros((1, H * GEOMETRY_TABLE)) if f is None else np.asarray(_tabulated(f, GEOMETRY_TABLE, H).values)
            for f in forces]
    return PeriodicForce(values=jnp.asarray(np.concatenate(vals)), n_per_mesh=GEOMETRY_TABLE,
                         lookup=stage_lookup(stage))


# ---------------------------------------------------------------------- chain
def _chain(spec: DatasetSpec):
    """The chain's structure (its parameters come per sample): one resonance if
    path_resonance_hz is given (placeholder values), noise if snr_db is."""
    from ..chain import MeasurementChain

    res = ((1e6, 1.0, 1.0),) if spec.path_resonance_hz is not None else ()
    return MeasurementChain(resonances=res, snr_db=0.0 if spec.snr_db is not None else None)


@jax.jit
def _fold(keys, c):
    return jax.vmap(lambda k: jax.random.fold_in(k, c))(keys)


def _chain_fn(chain, fs):
    key = ("chain", chain, fs)
    if key not in _CACHE:
        def one(x, keys, params):
            y = chain.filter(x, fs, params)
            return jax.vmap(chain.add_noise, in_axes=(0, 0, None))(y, keys, params) if chain.snr_db is not None else y
        _CACHE[key] = jax.jit(one)
    return _CACHE[key]


def apply_chain(spec: DatasetSpec, out: np.ndarray, lab: dict) -> np.ndarray:
    """The measurement chain on the acceleration channels of every finite sample (a copy)."""
    from ..chain import ChainParams, noise_keys

    if not any(getattr(spec, k) is not None for k in CHAIN_KEYS):
        return out
    out = np.array(out, np.float64)
    chain = _chain(spec)
    meas = [c for c, n in enumerate(spec.channels) if not n.startswith(("speed_", "mesh_force_", "dte_"))]
    if not meas:
        return out
    fn = _chain_fn(chain, float(spec.fs_hz))
    n = len(lab["sample"])
    get = lambda k, d: np.asarray(lab[k], np.float64) if k in lab else np.full(n, d)  # noqa: E731
    f, z, gn, snr = get("path_resonance_hz", 1e6), get("path_zeta", 0.05), get("path_gain", 1.0), get("snr_db", np.nan)
    keys = noise_keys(spec.seed, lab["sample"])
    for i in range(n):
        if not np.all(np.isfinite(out[i])):
            continue
        params = ChainParams(freq_hz=jnp.asarray([f[i]]), zeta=jnp.asarray([z[i]]), gain=jnp.asarray([gn[i]]),
                             direct_gain=jnp.asarray(chain.direct_gain, jnp.float64), snr_db=jnp.asarray(snr[i]))
        ck = jnp.stack([jax.random.fold_in(keys[i], c) for c in meas])
        out[i, meas] = np.asarray(fn(jnp.asarray(out[i, meas]), ck, params))
    return out


# ---------------------------------------------------------------------- checks before a run
def check_fault_gms(spec: DatasetSpec) -> None:
    """Refuse (ValueError naming faults[i]) a fault whose GMS, at some corner of its random
    sizes, falls below 5 % of its mean: the modal solver's phase linearisation fails
    there (`ModalSolver`'s own check); such faults need method = 'etdrk4'."""
    from .spec import GEOMETRY_AXES, _train, _where, geometries

    if spec.faults is None or spec.method != "modal":
        return
    W = spec.vmap_width
    for p, geo in ((p, g) for p in spec.presets for g in geometries({k: getattr(spec, k) for k in GEOMETRY_AXES})):
        st = _train(p, geo).stages[0]
        p = _where(p, geo)[len("preset "):]
        for e in spec.faults:
            if e.healthy:
                continue
            corners = e.corners()
            names = [k for k, _ in e.random]
            for a in range(0, len(corners), W):
                part = corners[a:a + W]
                part = part + [part[-1]] * (W - len(part))        # the block width: one compile
                vals = {k: np.array([getattr(c, k) for c in part], np.float64) for k in names}
                g, _, _ = gms_tables(st, e, vals, W)
                r = float(np.min(g.min(-1) / g.mean(-1)))
                if r < 0.05:
                    raise ValueError(f"faults[{e.index}]: its GMS falls to {r:.3g} of its mean on preset {p} "
                                     f"(contact lost), outside the modal solver's valid range (phase 'state'); "
                                     f"use method = 'etdrk4' (fixed sizes)")
