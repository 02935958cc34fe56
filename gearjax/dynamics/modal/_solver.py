"""`ModalSolver`, the fast batched path of a `Simulator`: validated and planned on the host
(the modes a mesh excites, the channels, the default steps and the event bounds), its
variants (another system, aligned modes, damping), the per-draw data of a batch, the pure
call through `diffrax.diffeqsolve`, and the jitted `run_batch` and `fast_run_batch`.
"""
from __future__ import annotations

import math
import typing
from typing import Any, Optional, Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ... import _checks
from ..antialias import decimate_centred
from ..assembly import System
from ..methods import AbstractSolver, refuse
from ..ode import OdeModel, static_deflection
from ._diffrax import ModalETDRK4, ModalTerm
from ._draws import (_combine, _Draws, _exc_force, _exc_mean, _MeshDraw, _tabulate, _with_fault_force,
                     excitation_has_jumps)
from ._events import BatchedGMS, gms_jump_cells
from ._plan import PHASES, _build_plan, _Plan, _Static


def _excited_modes(system: System) -> tuple:
    """Indices of the modes some mesh row excites (|Phi^T h| above 1e-10 of the largest, on
    the host); the others are never excited and the solver drops them."""
    Phi = np.asarray(system.modal_phi)
    bs = np.stack([Phi.T @ np.asarray(v) for m in system.meshes for v in (m.h0, m.h1)])
    mag = np.max(np.abs(bs), axis=0)
    return tuple(int(i) for i in np.nonzero(mag > 1e-10 * mag.max())[0])


def _channel_kinds(names: Sequence[str], lin: Sequence[str], system: System) -> tuple:
    out = []
    for nm in names:
        if nm in lin:
            out.append(("lin", nm))
        elif nm == "speed_in":
            out.append(("speed", int(system.motor_dof)))
        elif nm == "speed_out":
            out.append(("speed", int(system.brake_dof)))
        elif nm.startswith("mesh_force_"):
            out.append(("force", int(nm.rsplit("_", 1)[1])))
        elif nm.startswith("dte_"):
            out.append(("dte", int(nm.rsplit("_", 1)[1])))
        else:
            refuse("modal", "tach_channels" if nm.startswith("tach") else "speed_channels", f"channels: {nm!r}")
            raise ValueError(f"channels: {nm!r} is not supported by the modal solver")
    return tuple(out)


@typing.final
class ModalSolver(AbstractSolver):
    """The fast batched path of a `Simulator` (package doc): the same system, output grid
    and channels, solved by `ModalETDRK4` in diffrax.

    sim: a `Simulator` (its system, fs_hz, n_out, n_lead, channels, phase);
    steps_per_sample: ETDRK4 steps per output sample (default: in the state phase steps of
        at most 20 us, at least 1 per sample; in the nominal phase at most 10 us, at least 2
        per sample; at most 5 us when the GMS table has jumps, spur pairs; docs/performance.md);
    n_sub: sub-samples per step of the state-independent force (even; default 8, and with
        the state phase's default steps of a jump-free mesh as many as keep them at most
        1.25 us apart: 16 at 50 kHz);
    block: output samples per block, over which the mesh phase is linearised (default 8;
        with GMS jumps at most 0.2 ms and 8 samples up to 50 kHz, above it at most 0.16 ms and
        32 samples: the jump times follow the straight line; docs/performance.md);
    blocks_per_step: blocks per diffrax step (default 32: 512 samples; fewer for short signals);
    dtype: "float64" (default) or "float32" (the chain's state, coefficients, outputs);
    phase: "state" or "nominal" (default: the simulator's);
    excitation_table: points per mesh of the hunting-period tables a `MeshExcitation`
        is turned into (one gather pair per value instead of four per pair in contact;
        "auto": 2048 for jump-free excitations with hunting periods up to 128 meshes,
        else None: the per-pair curves as given);
    max_speed_rps: the largest input speed of the static event bound (default 100).
    Validated on the host, before anything is computed.
    """

    plan: _Plan
    system: System
    rows: jnp.ndarray
    st: _Static = eqx.field(static=True)
    lin_names: tuple = eqx.field(static=True)
    max_speed_rps: float = eqx.field(static=True)
    excitation_table: Any = eqx.field(static=True)
    fault_forces: tuple = ()      # per mesh: the simulator's tooth-fault displacement force, or None
    oversample: int = eqx.field(static=True, default=1)   # the simulator's (`gearjax.dynamics.antialias`)
    n_out: int = eqx.field(static=True, default=0)        # output samples (at the simulator's fs_hz)
    filtered: tuple = eqx.field(static=True, default=())  # per channel: low-passed (accelerations)

    def __init__(self, sim, steps_per_sample: Optional[int] = None, n_sub: Optional[int] = None,
                 block: Optional[int] = None,
                 dtype: str = "float64",
                 phase: Optional[str] = None, excitation_table="auto", max_speed_rps: float = 100.0,
                 blocks_per_step: int = 32):
        from ..simulate import Simulator

        if not isinstance(sim, Simulator):
            raise ValueError(f"sim must be a Simulator, got {type(sim).__name__}")
        if sim.contact_loss:
            refuse("modal", "contact_loss", "contact_loss = True")
        if any(m.moving_load_centre for m in sim.system.meshes):
            refuse("modal", "moving_load_centre", "load_centre = 'moving'")
        if any(m.angle is not None for m in sim.system.meshes):
            refuse("modal", "through_face_bgu", "faults: FaceFault contact = 'bgu' (use contact 'kept' or 'lost')")
        if sim.system.modal_c is None:
            raise ValueError("the simulator's system has no modal damping (modal_c); the modal solver "
                             "needs C diagonal in the modes of (K_mean, M)")
        system = sim.system
        cells = tuple(gms_jump_cells(m.gms) for m in system.meshes)
        q = int(getattr(sim, "oversample", 1))
        fs = float(sim.fs_hz) * q                  # the integration grid (`Simulator(oversample=q)`)
        jumps = any(cells)
        # a table over several mesh periods (a faulted tooth, `gearjax.mesh.faults`): the
        # cells within one period, with their increments per period
        cells = tuple(gms_jump_cells(m.gms, periods=int(getattr(m, "n_periods", 1))) for m in system.meshes)
        phase = sim.phase if phase is None else phase
        _checks.choice("phase", phase, PHASES)
        # default steps (scripts/accuracy_fast.py against ETDRK4 at 0.625 us, docs/performance.md):
        # a GMS with jumps (spur) moves the phase hardest: <= 5 us, 8 sub-samples. Else the force's
        # sub-samples set the accuracy, at most 1.25 us apart: 20 us steps (8 sub-samples of 2.5 us)
        # put the ten largest mesh harmonics of khk DIN 7 3.8 % off in the nominal phase. With 16
        # sub-samples of 1.25 us, 20 us steps are within 0.72 % in the state phase (khk, phm09) but
        # 2.0 % off in the nominal phase (khk), which keeps 10 us steps (0.52 %)
        default_sub = steps_per_sample is None and n_sub is None and not jumps and phase == "state"
        if steps_per_sample is None:
            steps_per_sample = (max(1, math.ceil(2e5 / fs - 1e-9)) if jumps else
                                max(1, math.ceil(5e4 / fs - 1e-9)) if phase == "state" else
                                max(2, math.ceil(1e5 / fs - 1e-9)))
        if n_sub is None:
            n_sub = max(8, 2 * math.ceil(8e5 / (2 * fs * steps_per_sample) - 1e-9)) if default_sub else 8
        if block is None:                # jumps: the phase's straight line over <= 0.16-0.2 ms (docs/performance.md)
            block = ((max(1, min(8, int(round(2e-4 * fs)))) if fs <= 5e4 else min(32, int(1.6e-4 * fs + 1e-9)))
                     if jumps else 8)
        S = _checks.integer("steps_per_sample", steps_per_sample, 1, 1000)
        n_sub = _checks.integer("n_sub", n_sub, 2, 256)
        if n_sub % 2:
            raise ValueError(f"n_sub = {n_sub} is outside its valid range (even numbers in [2, 256])")
        block = _checks.integer("block", block, 1, 100_000)
        blocks_per_step = _checks.integer("blocks_per_step", blocks_per_step, 1, 100_000)
        _checks.choice("dtype", dtype, ("float64", "float32"))
        for j, m in enumerate(system.meshes):
            g = np.asarray(m.gms)
            if phase == "state" and float(g.min()) < 0.05 * float(g.mean()):
                raise ValueError(f"phase = 'state' is outside the modal solver's valid range for mesh {j}: its GMS "
                                 f"falls to {g.min() / g.mean():.3g} of its mean (a fault removes all contact), "
                                 f"where the block's phase linearisation fails (measured: 23 % RMS error); use "
                                 f"phase = 'nominal' or the Simulator's own solver")
        if excitation_table not in ("auto", None):
            excitation_table = _checks.integer("excitation_table", excitation_table, 8, 100_000)
        max_speed = _checks.number("max_speed_rps", max_speed_rps, 0.0, 1000.0, lo_open=True, unit="rps")
        meshes = system.meshes
        active = _excited_modes(system)
        h = 1.0 / (fs * S)
        n_ev = []
        for m in meshes:
            nu_max = 1.05 * max_speed * float(m.speed_ratio) * float(m.teeth_driver)
            if nu_max * h > 0.5:
                raise ValueError(f"max_speed_rps = {max_speed:g} is outside its valid range (0, "
                                 f"{0.5 / (1.05 * h * float(m.speed_ratio) * float(m.teeth_driver)):g}] rps at "
                                 f"fs_hz = {fs:g} with {S} steps per sample (half a mesh period per step)")
            n_ev.append(int(math.floor(nu_max * block / fs)) + 1)
        n_lead_f, n_out_f = (sim.n_lead_fine, sim.n_out_fine) if q > 1 else (sim.n_lead, sim.n_out)
        total = n_lead_f + n_out_f
        n_sb = max(1, min(int(blocks_per_step), int(math.ceil(total / block))))
        n_macro = int(math.ceil(total / (block * n_sb)))
        lin = tuple(sim.linear_channels)
        st = _Static(active=active, n_mesh=len(meshes), fs=fs, S=S, M=n_sub, K=block, n_sb=n_sb,
                     n_lead=int(n_lead_f),
                     n_out=int(n_out_f), n_macro=n_macro, phase=phase, dtype=dtype, gms_cells=cells,
                     n_events=tuple(n_ev), channels=_channel_kinds(sim.channel_names, lin, system),
                     slow=tuple(bool(v) for v in np.asarray(system.modal_omega)[np.asarray(active)] * (block / fs) < 1.0),
                     gms_periods=tuple(int(getattr(m, "n_periods", 1)) for m in meshes))
        self.st = st
        self.system = system
        self.rows = sim.rows
        self.lin_names = lin
        self.max_speed_rps = max_speed
        self.excitation_table = excitation_table
        self.plan = _build_plan(system, st, sim.rows, lin)
        self.fault_forces = tuple(getattr(sim, "fault_forces", ()) or (None,) * len(meshes))
        self.oversample = q
        self.n_out = int(sim.n_out)
        self.filtered = tuple(nm in lin for nm in sim.channel_names)

    # ---------------------------------------------------------------- variants
    def with_system(self, system: System) -> "ModalSolver":
        """The same solver on another system of the same structure (e.g. other damping:
        traceable, exact gradients)."""
        plan = _build_plan(system, self.st, self.rows, self.lin_names)
        return eqx.tree_at(lambda s: (s.system, s.plan), self, (system, plan))

    def with_fault_forces(self, forces: tuple) -> "ModalSolver":
        """The same solver with other per-mesh fault displacement forces (None: none), e.g.
        none where a dataset gives each draw its own faulty table and force."""
        if len(forces) != self.st.n_mesh:
            raise ValueError(f"forces: {len(forces)} given, the train has {self.st.n_mesh} meshes")
        return eqx.tree_at(lambda s: s.fault_forces, self, tuple(forces), is_leaf=lambda x: x is None)

    def aligned(self, system: System) -> System:
        """Another concrete system of the same structure (e.g. other rig stiffnesses) with
        its modes reordered so that the ones the meshes excite occupy this solver's active
        slots (host side; then `with_system` of it, or of a batch of them, is exact): the
        modes are sorted by frequency, and a change of the rig may move an excited mode
        past one that no mesh excites. ValueError if it excites more modes than this one."""
        n = system.modal_phi.shape[1]
        act = list(_excited_modes(system))
        slots = list(self.st.active)
        if len(act) > len(slots):
            raise ValueError(f"the system's meshes excite {len(act)} modes, this solver's {len(slots)}: "
                             f"not of the same structure")
        rest = [i for i in range(n) if i not in act]
        perm = np.empty(n, dtype=int)
        free = [i for i in range(n) if i not in slots[:len(act)]]
        perm[slots[:len(act)]] = act
        perm[free] = rest
        return eqx.tree_at(lambda s: (s.modal_omega, s.modal_phi, s.modal_c), system,
                           (system.modal_omega[perm], system.modal_phi[:, perm], system.modal_c[perm]))

    @property
    def n_channels(self) -> int:
        return len(self.st.channels)

    def bytes_per_draw(self) -> int:
        """Memory a draw holds while its batch is solved [bytes]: the saved blocks of output
        (twice: before and after slicing) in the output dtype, and one block's working
        arrays (float64: sub-samples, stage values, increments)."""
        st = self.st
        item = 4 if st.dtype == "float32" else 8
        sig = 2 * item * self.n_channels * st.K * st.n_sb * st.n_macro
        work = 8 * st.K * st.S * ((st.M + 1) * (2 + st.n_mesh) + 4 * st.n_active + 12 * st.n_mesh)
        return int(sig + work)

    def table_points(self, excitations) -> tuple:
        """Points per mesh of the hunting-period table each excitation is turned into (None:
        used as given), resolving "auto" from the (concrete) excitations on the host."""
        excs = tuple(excitations) if excitations is not None else (None,) * self.st.n_mesh
        out = []
        for e in excs:
            n = self.excitation_table
            if e is None or not e.pair_curves:
                n = None
            elif n == "auto":
                n = 2048 if (not excitation_has_jumps(e) and e.hunting_period <= 128) else None
            out.append(n)
        return tuple(out)

    def _resolve_excitations(self, excitations, points=None):
        excs = tuple(excitations) if excitations is not None else (None,) * self.st.n_mesh
        if len(excs) != self.st.n_mesh:
            raise ValueError(f"excitations: {len(excs)} given, the train has {self.st.n_mesh} meshes")
        points = self.table_points(excs) if points is None else points
        return tuple(e if n is None else _tabulate(e, n) for e, n in zip(excs, points))

    # ---------------------------------------------------------------- per-draw data
    def _draws(self, system: System, speeds, loads, excs, gms, exc_events):
        st = self.st
        B = speeds.shape[0]
        r = system.speed_ratio
        # the external forces about the rigid rotation (the brake; the drag in the "absolute"
        # damping frame), as the ETDRK4 step has them: `OdeModel.external_relative`
        Fc = jax.vmap(lambda s, l: OdeModel(system=system, speed_hz=s, load_nm=l, excitations=())
                      .external_relative(0.0))(speeds, loads)
        Phi = system.modal_phi
        qs = (Fc @ Phi) / system.modal_omega[None, :] ** 2                 # (B, n) all modes
        us = qs @ Phi.T                                                    # (B, n)
        gms = tuple(gms) if gms is not None else (None,) * st.n_mesh
        meshes, e_mean, ds_rows, k0s, f0s = [], [], [], [], []
        for j, m in enumerate(system.meshes):
            e = excs[j]
            table, offset, k_mean = m.gms, None, m.k_mean
            if m.crown is not None:             # crowned: the loaded GMS and offset per draw's load
                loaded = jax.vmap(m.at_load)(loads)
                c = st.gms_cells[j]
                cells = jnp.broadcast_to(jnp.asarray(c if c else (-1,), jnp.int32), (B, max(1, len(c))))
                table = BatchedGMS(table=loaded.gms, cells=cells)
                offset = loaded.offset
                k_mean = jnp.mean(m.gms) if m.k_lin is None else m.k_lin
            if gms[j] is not None:
                if not isinstance(gms[j], BatchedGMS):
                    raise ValueError(f"gms[{j}] must be a BatchedGMS (BatchedGMS.from_tables(tables))")
                table = gms[j]
            ev = exc_events[j] if exc_events is not None else excitation_has_jumps(e)
            meshes.append(_MeshDraw(nu=speeds * float(m.speed_ratio) * float(m.teeth_driver),
                                    u_s0=us[:, m.phase_dof], gms=table, k_mean=k_mean, offset=offset, exc=e,
                                    exc_events=bool(ev) and e is not None and e.pair_curves,
                                    exc_nominal=e is not None and e.lookup == "nominal",
                                    periods=int(getattr(m, "n_periods", 1))))
            ds_rows += [us @ m.h0, us @ m.h1]
            em = _exc_mean(e, B)
            if offset is not None:
                em = em + jnp.mean(offset, -1)
            e_mean.append(em)
            # the static solution at t = 0 (`ode.static_deflection`: tau0 = 0), per draw
            k0s.append(table.table[:, 0] if isinstance(table, BatchedGMS) else jnp.broadcast_to(table[0], (B,)))
            f0 = jnp.zeros(B)
            if e is not None:
                f0 = f0 + _exc_force(e, jnp.zeros((1, B)))[0]
            if offset is not None:
                f0 = f0 + offset[:, 0]
            f0s.append(f0)
        x0 = jax.vmap(lambda f, k, g: static_deflection(system, f, k, g))(Fc, jnp.stack(k0s, -1), jnp.stack(f0s, -1))
        # the reference compression of the dk split: static response to the load and to the
        # mean profile-error force (with DIN 7 slope deviations the larger of the two); the
        # tilt rows keep all of theirs in the chain (their static share is negligible)
        Fr = Fc - sum(em[:, None] * m.h0[None, :] for em, m in zip(e_mean, system.meshes))
        ur = ((Fr @ Phi) / system.modal_omega[None, :] ** 2) @ Phi.T
        d_ref = jnp.stack([ur @ v for m in system.meshes for v in (m.h0, jnp.zeros_like(m.h1))])
        act = np.asarray(st.active)
        q0 = (x0 * system.mass[None, :]) @ Phi[:, act] - qs[:, act]
        Y0 = jnp.concatenate([q0.T, jnp.zeros_like(q0.T)]).astype(jnp.dtype(st.dtype))
        d_s = jnp.stack(ds_rows)
        c0 = []
        for kind, arg in st.channels:
            if kind == "speed":
                c0.append(speeds * r[arg])
            elif kind == "dte":
                c0.append(d_s[2 * arg])
            elif kind == "force":
                c0.append(system.meshes[arg].k_mean * d_s[2 * arg])
            else:
                c0.append(jnp.zeros(B))
        meshes = [_combine(md, d_ref[2 * j], st.gms_cells[j]) for j, md in enumerate(meshes)]
        return _Draws(meshes=tuple(meshes), d_ref=d_ref, d_o=d_s - d_ref, c0=jnp.stack(c0)), Y0

    # ---------------------------------------------------------------- core (pure)
    def __call__(self, speed_rps, load_nm, excitations=None, gms=None, exc_events=None):
        """Signals (B, n_channels, n_out) of a batch: pure and traceable (jit/grad).

        speed_rps, load_nm: (B,) [rps], [N m]; excitations: one batched `MeshExcitation`
        or `PeriodicForce` per mesh (or None: ideal gears); gms: optional per-mesh
        `BatchedGMS` (per-draw stiffness tables); exc_events: optional per-mesh flags
        (static) for the located profile-force jumps (default: detected, or assumed when
        the tables are traced)."""
        st = self.st
        system = self.system
        speeds = jnp.atleast_1d(jnp.asarray(speed_rps, jnp.float64))
        loads = jnp.broadcast_to(jnp.asarray(load_nm, jnp.float64), speeds.shape)
        speeds = eqx.error_if(speeds, speeds > self.max_speed_rps,
                              "speed_rps exceeds the ModalSolver's max_speed_rps (event bound)")
        excs = self._resolve_excitations(excitations)
        B = speeds.shape[0]
        if any(f is not None for f in self.fault_forces):
            if exc_events is None:
                exc_events = tuple(excitation_has_jumps(e) for e in excs)
            exc_events = tuple(bool(ev) and f is None for ev, f in zip(exc_events, self.fault_forces))
            excs = tuple(e if f is None else _with_fault_force(e, f, B) for e, f in zip(excs, self.fault_forces))
        draws, Y0 = self._draws(system, speeds, loads, excs, gms, exc_events)
        dt = jnp.dtype(st.dtype)
        K = st.K * st.n_sb                                                  # samples per diffrax step
        term = ModalTerm(plan=self.plan, draws=draws, st=st)
        grid = jnp.arange(st.n_macro + 1, dtype=jnp.float64) * (K / st.fs)
        first = st.n_lead // K
        saveat = diffrax.SaveAt(ts=grid[first + 1:], fn=lambda t, y, args: y[1])
        out0 = jnp.zeros((K, len(st.channels), B), dt)
        sol = diffrax.diffeqsolve(term, ModalETDRK4(), t0=0.0, t1=grid[-1], dt0=None, y0=(Y0, out0),
                                  saveat=saveat, stepsize_controller=diffrax.StepTo(ts=grid),
                                  adjoint=diffrax.RecursiveCheckpointAdjoint(), max_steps=st.n_macro)
        ys = sol.ys                                                        # (n_save, K, n_ch, B)
        sig = jnp.transpose(ys, (3, 2, 0, 1)).reshape(B, len(st.channels), -1)
        a = st.n_lead - first * K
        sig = sig[:, :, a:a + st.n_out] + draws.c0.T[:, :, None]
        sig = decimate_centred(sig, self.oversample, self.filtered, self.n_out)
        return sig.astype(dt)   # (diffrax promotes the saved state to float64)

    def check_inputs(self, speed_rps, load_nm, excitations=None) -> tuple:
        """Host-side validation of a batch: (speeds (B,), loads (B,)) as numpy arrays."""
        speeds = np.atleast_1d(np.asarray(speed_rps, dtype=float))
        if speeds.ndim != 1 or speeds.size == 0:
            raise ValueError(f"speed_rps must be a non-empty 1-D array, got shape {speeds.shape}")
        loads = np.broadcast_to(np.asarray(load_nm, dtype=float), speeds.shape)
        bad = ~np.isfinite(speeds) | (speeds <= 0) | (speeds > self.max_speed_rps)
        if np.any(bad):
            raise ValueError(f"speed_rps = {float(speeds[bad][0])!r} is outside its valid range "
                             f"(0, {self.max_speed_rps:g}] rps (ModalSolver max_speed_rps)")
        bad = ~np.isfinite(loads) | (loads < 0) | (loads > 1e6)
        if np.any(bad):
            raise ValueError(f"load_nm = {float(loads[bad][0])!r} is outside its valid range [0, 1000000.0] N m")
        if excitations is not None:
            excs = tuple(excitations)
            if len(excs) != self.st.n_mesh:
                raise ValueError(f"excitations: {len(excs)} given, the train has {self.st.n_mesh} meshes")
            for j, e in enumerate(excs):
                if e is not None:
                    lead = jax.tree_util.tree_leaves(e)[0].shape[0]
                    if lead != speeds.size:
                        raise ValueError(f"excitations[{j}] has {lead} draws, speed_rps has {speeds.size}")
        return speeds, np.array(loads)

    def resolve_tables(self, excitations) -> tuple:
        """The batched excitations with the tables this solver looks them up in: which
        tables is decided on the host (`table_points`), their values built in a jitted
        call of their own."""
        return _resolve_jit(self, tuple(excitations), self.table_points(excitations))

    def run_batch(self, speed_rps, load_nm, excitations=None, gms=None):
        """Validated (host side) and jitted `__call__`: (B, n_channels, n_out) array."""
        speeds, loads = self.check_inputs(speed_rps, load_nm, excitations)
        excs = tuple(excitations) if excitations is not None else None
        ev = tuple(excitation_has_jumps(e) for e in excs) if excs is not None else None
        if excs is not None:
            excs = self.resolve_tables(excs)
        return _modal_jit(self, jnp.asarray(speeds), jnp.asarray(loads), excs, gms, ev)


@eqx.filter_jit
def _resolve_jit(solver, excitations, points):
    return solver._resolve_excitations(excitations, points)


@eqx.filter_jit
def _modal_jit(solver, speeds, loads, excitations, gms, exc_events):
    return solver(speeds, loads, excitations, gms, exc_events)


def fast_run_batch(sim, speed_rps, load_nm, excitations=None, gms=None, **options):
    """`Simulator.run_batch` through the modal solver: (B, n_channels, n_out) array.

    options: those of `ModalSolver`. Chunk-friendly: a chunk of draws is one call (the
    compiled code is reused for chunks of the same size); memory per draw:
    `ModalSolver(sim).bytes_per_draw()`."""
    return ModalSolver(sim, **options).run_batch(speed_rps, load_nm, excitations, gms)
