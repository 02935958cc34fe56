"""Simulation: operating point + profile-error excitations -> vibration signals.

`Simulator` is an `equinox.Module` built once per train and numerics (validated before
any computation). Its `__call__(speed_rps, load_nm, excitations)` is pure, so `jax.jit`,
`jax.vmap` and `jax.grad` compose with it; `.simulate()` is the host-side convenience
(draws keyed by `gearjax.random`, numpy out). Output channels (accelerations in g, SI
otherwise):
- "vertical", "horizontal", "axial": sums over all wheels of the y, x, z accelerations
  (the group's model sums the two wheels);
- "input", "output": y acceleration of the input pinion and of the output gear (the
  bearings of the input and output shafts);
- "x_<wheel>", "y_<wheel>", "z_<wheel>": per wheel; "speed_in", "speed_out" [rps];
- "mesh_force_<j>" [N] and "dte_<j>" [m] (dynamic transmission error, the mesh
  compression delta) of mesh j (0-based);
- "acc_<dof>": the acceleration of any DOF in SI units (m/s^2, rad/s^2);
- "tach", "tach_out" [V]: a 0/5 V square tachometer of the input shaft (from the motor
  DOF's, the pinion's, simulated angle) and of the output shaft (the brake DOF's), with
  `tach_pulses_per_rev` rising edges per revolution (`tach_voltage`); for
  `gearjax.signals.angular_resample(x, fs, tach=..., pulses_per_rev=...)`.

Speed and load may vary in time: pass a `SpeedProfile` / `LoadProfile`
(`gearjax.dynamics.speed`) in place of the scalars. A profile's time is the simulation
time: t = 0 at the start of the settling lead, the kept record starts at `settle_s`
(`SimResult.t` is on the same clock); so a run-up that starts with the record is
`RampSpeed(10, 40, sim.settle_s, sim.settle_s + T)`, settled at 10 rps.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import typing
from typing import Optional, Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _checks
from .._cache import BoundedCache
from ..random import check_seed, draw_keys, stage_keys
from .assembly import System, assemble, natural_frequencies, with_damping
from .etdrk4 import ETDMatrices, etd_matrices, etd_squarings, integrate
from .ode import OdeModel, static_equilibrium
from .speed import LoadProfile, SpeedProfile, stack_profiles
from .antialias import HALF_PERIODS, check_oversample, decimate_centred, fine_grid
from .limits import check_operating_point, check_request_memory, default_channels, solve_bytes  # noqa: F401
from .methods import ETDRK4, AbstractMethod, AbstractSolver, ETDRK4Solver, check_adjoint, lead_axis, refuse
from .channels import G_ACC, TACH_CHANNELS, TACH_VOLTS, channel_rows, tach_voltage  # noqa: F401  (re-exported)
from .result import SimResult
from .train import TrainConfig, check_zeta

__all__ = ["Simulator", "SimResult", "default_channels", "check_operating_point", "check_request_memory",
           "solve_bytes", "G_ACC", "TACH_VOLTS", "tach_voltage"]

# Largest request a Simulator accepts: int32 indexing of the time grid, and a signal
# buffer that a machine holds (per draw: channels x samples float64).
MAX_SAMPLES = 2**31 - 1


@typing.final
class Simulator(eqx.Module):
    """Compiled-once simulation of one train at one sampling rate and duration.

    train: `TrainConfig` (e.g. `gearjax.get_train("khk")`); fs_hz: output rate [Hz];
    duration_s: kept signal [s]; settle_s: discarded transient [s] (None: 7 time
    constants of the lowest mode, 0.05-1 s); max_step_us: largest internal step [us]
    (default 10; its accuracy: docs/performance.md); contact_loss: clip the mesh force
    at zero when the teeth separate; channels: output channel names (module doc);
    zeta: modal damping ratio overriding the rig's (scalar or per mode);
    phase: "state" (mesh phase from the pinion's rotation state, default) or "nominal"
    (from the rigid rotation: smooth in all parameters, for calibration gradients);
    excitation_table: None (exact per-pair excitation at every stage) or points per mesh
    of a table over the hunting period (faster in large CPU batches; smears the force
    jumps at engagement: docs/performance.md); tach_pulses_per_rev: rising
    edges per shaft revolution of the "tach" / "tach_out" channels; oversample: q >= 1,
    integrate on a grid q times finer and low-pass the acceleration channels before
    sampling them at fs_hz, as a measuring system does (`gearjax.dynamics.antialias`:
    80 dB from fs/2; without it, content above fs/2 folds onto the spectrum); needs
    settle_s >= 25 / fs_hz. load_centre: "fixed" (default: the mesh force's resultant at
    the face centre, the load spread over the whole face as in the group's model) or
    "moving" (its axial position and the tilting stiffness follow the contact lines and
    any faulted slices at each phase: `gearjax.dynamics.assembly.assemble`; helical
    tilt/axial response; this solver only, not `ModalSolver`). adjoint: how diffrax
    differentiates the solve (default `diffrax.RecursiveCheckpointAdjoint()`: reverse mode,
    `jax.grad`; `diffrax.ForwardMode()`: forward mode, `jax.jvp` / `jax.jacfwd`; its compile
    cost: docs/performance.md). This solver only: `ModalSolver` stays in
    reverse mode.

    method: how it is solved, a value (`gearjax.dynamics.methods`): `ETDRK4(max_step_us,
    adjoint)` (the default, built from max_step_us and adjoint) or `Modal(...)` (the fast
    batched method); what a method does not support is refused by name here, before any
    work (`methods.SUPPORT`, `gearjax info --methods`). `solver` is the method's solver of
    this problem (`AbstractSolver`); `__call__`, `run`, `run_batch` and `simulate` run it.

    The arrays (`system`, `mats`, the channel rows) are pytree leaves: a Simulator with
    other damping (`with_damping`) or other propagators reuses the compiled code.
    """

    system: System
    mats: Optional[ETDMatrices]             # ETDRK4's propagators (None under another method)
    rows: jnp.ndarray                       # (n_linear_channels, n) acceleration -> channel
    train: TrainConfig = eqx.field(static=True)
    fs_hz: float = eqx.field(static=True)
    n_out: int = eqx.field(static=True)
    n_lead: int = eqx.field(static=True)
    steps: int = eqx.field(static=True)
    contact_loss: bool = eqx.field(static=True)
    phase: str = eqx.field(static=True)
    channel_names: tuple = eqx.field(static=True)
    linear_channels: tuple = eqx.field(static=True)
    n_per_mesh: Optional[int] = eqx.field(static=True)
    squarings: tuple = eqx.field(static=True)
    fault_forces: tuple = ()                # per mesh: the faults' displacement force table, or None
    tach_pulses_per_rev: int = eqx.field(static=True, default=1)
    oversample: int = eqx.field(static=True, default=1)
    n_lead_fine: int = eqx.field(static=True, default=0)    # the integration grid (fs_hz * oversample)
    n_out_fine: int = eqx.field(static=True, default=0)
    method: AbstractMethod = eqx.field(static=True, default=ETDRK4())
    modal: Optional[AbstractSolver] = None  # the bound solver of a method other than ETDRK4

    def __init__(self, train: TrainConfig, fs_hz: float, duration_s: float, settle_s: Optional[float] = None,
                 max_step_us: float = 10.0, contact_loss: bool = False, channels: Optional[Sequence[str]] = None,
                 zeta=None, n_phase: int = 512, phase: str = "state", excitation_table: Optional[int] = None,
                 faults=None, tach_pulses_per_rev: int = 1, oversample: int = 1, load_centre: str = "fixed",
                 adjoint: Optional[diffrax.AbstractAdjoint] = None, method: Optional[AbstractMethod] = None):
        if not isinstance(train, TrainConfig):
            raise ValueError(f"train must be a TrainConfig (e.g. gearjax.get_train('khk')), "
                             f"got {type(train).__name__}")
        fs = _checks.number("fs_hz", fs_hz, 0.0, 1e8, lo_open=True, unit="Hz")
        dur = _checks.number("duration_s", duration_s, 0.0, None, lo_open=True, unit="s")
        step_us = _checks.number("max_step_us", max_step_us, 0.01, 1000.0, unit="us")
        settle = _checks.number("settle_s", settle_s, 0.0, None, unit="s", optional=True)
        _checks.flag("contact_loss", contact_loss)
        _checks.choice("phase", phase, ("state", "nominal"))
        _checks.choice("load_centre", load_centre, ("fixed", "moving"))
        _checks.integer("n_phase", n_phase, 16, 1_000_000)
        ppr = _checks.integer("tach_pulses_per_rev", tach_pulses_per_rev, 1, 10_000)
        q = check_oversample(oversample, fs)
        if excitation_table is not None:
            _checks.integer("excitation_table", excitation_table, 8, 100_000)
        if zeta is not None:
            check_zeta(zeta)
        check_adjoint(adjoint)
        if method is None:
            method = ETDRK4(max_step_us=step_us, adjoint=adjoint)
        elif not isinstance(method, AbstractMethod):
            raise ValueError(f"method must be a method value (gearjax.ETDRK4(), gearjax.Modal()), "
                             f"got {type(method).__name__}")
        elif adjoint is not None and isinstance(adjoint, diffrax.ForwardMode):
            refuse(method.name, "forward_mode", "adjoint = ForwardMode()")
        elif step_us != 10.0 or adjoint is not None:
            raise ValueError(f"max_step_us / adjoint are ETDRK4's options: give them in method = ETDRK4(...), "
                             f"not beside method = {type(method).__name__}(...)")
        if isinstance(method, ETDRK4):
            step_us = method.max_step_us
        self._refuse_unsupported(method, train, contact_loss, load_centre, faults, channels)
        n_out = int(round(dur * fs))
        if n_out < 2:
            raise ValueError(f"duration_s = {_checks.fmt(duration_s)} is outside its valid range "
                             f"[{2 / fs:g}, inf) s (fewer than 2 samples at fs_hz = {fs:g})")
        steps = max(1, int(math.ceil(1e6 / (step_us * fs * q) - 1e-9)))     # per fine-grid sample
        _check_grid(0, n_out, steps, fs, q)
        names = tuple(channels) if channels is not None else default_channels(train)
        rows, _ = channel_rows(train, names)
        if settle is not None:
            n_lead = int(math.ceil(settle * fs - 1e-9))
            check_oversample(q, fs, n_lead)
            _check_grid(n_lead, n_out, steps, fs, q)
        from .assembly import stage_faults

        per_stage = stage_faults(train, faults)
        system = assemble(train, n_phase=n_phase, zeta=zeta, faults=per_stage, load_centre=load_centre)
        if settle is None:
            freqs, _ = natural_frequencies(system.mass, system.K_mean())
            zmin = max(float(np.min(np.atleast_1d(train.rig.zeta if zeta is None else zeta))), 1e-3)
            settle = min(1.0, max(0.05, 7.0 / (2 * math.pi * zmin * float(freqs[0]))))
            n_lead = int(math.ceil(settle * fs - 1e-9))
            check_oversample(q, fs, n_lead)
        _check_grid(n_lead, n_out, steps, fs, q)
        h = 1.0 / (fs * q * steps)
        lin = tuple(nm for nm in names if nm in rows)
        self.system = system
        self.squarings = etd_squarings(system, h)
        self.mats = etd_matrices(system, h, self.squarings) if isinstance(method, ETDRK4) else None
        self.rows = jnp.asarray(np.stack([rows[nm] for nm in lin])) if lin else jnp.zeros((0, system.n))
        self.train = train
        self.fs_hz = fs
        self.n_out = n_out
        self.n_lead = n_lead
        self.steps = steps
        self.contact_loss = bool(contact_loss)
        self.phase = phase
        self.channel_names = names
        self.linear_channels = lin
        self.n_per_mesh = excitation_table
        self.fault_forces = tuple(_fault_force(st, fs, n_phase) for st, fs in zip(train.stages, per_stage))
        self.tach_pulses_per_rev = ppr
        self.oversample = q
        self.n_lead_fine, self.n_out_fine = fine_grid(n_lead, n_out, q)
        self.method = method
        self.modal = None if isinstance(method, ETDRK4) else method.bind(self)

    @staticmethod
    def _refuse_unsupported(method, train, contact_loss, load_centre, faults, channels) -> None:
        """What `method` does not support, refused by name before any work (`methods.SUPPORT`)."""
        from ..mesh.faults import FaceFault, parse_fault

        name = method.name
        if contact_loss:
            refuse(name, "contact_loss", "contact_loss = True")
        if load_centre == "moving":
            refuse(name, "moving_load_centre", "load_centre = 'moving'")
        for f in faults or ():
            f = parse_fault(f) if isinstance(f, str) else f
            if isinstance(f, FaceFault) and f.contact == "bgu":
                refuse(name, "through_face_bgu", "faults: FaceFault contact = 'bgu'")
        for nm in channels or ():
            if nm in TACH_CHANNELS:
                refuse(name, "tach_channels", f"channels: {nm!r}")
            if nm in ("speed_in", "speed_out") or nm.startswith(("mesh_force_", "dte_")):
                refuse(name, "speed_channels", f"channels: {nm!r}")

    @property
    def adjoint(self) -> Optional[diffrax.AbstractAdjoint]:
        """How diffrax differentiates ETDRK4's solve (None: reverse mode; None under another method)."""
        return self.method.adjoint if isinstance(self.method, ETDRK4) else None

    @property
    def solver(self) -> AbstractSolver:
        """The method's solver of this problem (`gearjax.dynamics.methods.AbstractSolver`)."""
        return ETDRK4Solver(sim=self) if self.modal is None else self.modal

    # ---------------------------------------------------------------- properties
    @property
    def fs(self) -> float:
        return self.fs_hz

    @property
    def h(self) -> float:
        """Internal step [s]."""
        return 1.0 / (self.fs_hz * self.oversample * self.steps)

    @property
    def settle_s(self) -> float:
        return self.n_lead / self.fs_hz

    @property
    def natural_frequencies_hz(self) -> np.ndarray:
        """Natural frequencies [Hz] of the cycle-averaged system."""
        return np.asarray(self.system.modal_omega) / (2 * np.pi)

    def times(self) -> np.ndarray:
        """Output sample times [s] (after the settling lead)."""
        return self.settle_s + np.arange(self.n_out) / self.fs_hz

    # ---------------------------------------------------------------- variants
    def with_damping(self, zeta) -> "Simulator":
        """The same simulator with modal damping zeta (traceable; exact gradients)."""
        return self.with_system(with_damping(self.system, self.train.rig, zeta))

    def with_squarings(self, squarings: tuple) -> "Simulator":
        """The same simulator with other (static) squaring counts of its propagators, e.g.
        the largest over several systems, so that one compiled program serves them all
        (`with_system`); more squarings than a system's norm needs keep its accuracy."""
        self._etdrk4_only("with_squarings")
        sq = tuple(int(k) for k in squarings)
        if len(sq) != len(self.squarings) or min(sq) < 0:
            raise ValueError(f"squarings = {squarings!r} must be {len(self.squarings)} counts >= 0")
        new = copy.copy(self)
        object.__setattr__(new, "squarings", sq)
        return new.with_system(self.system)

    def with_adjoint(self, adjoint: Optional[diffrax.AbstractAdjoint]) -> "Simulator":
        """The same simulator differentiated by another diffrax adjoint (None: the default,
        reverse mode), e.g. `diffrax.ForwardMode()` for `jax.jvp`."""
        check_adjoint(adjoint)
        if adjoint is not None:
            refuse(self.method.name, "forward_mode" if isinstance(adjoint, diffrax.ForwardMode) else "reverse_mode",
                   f"adjoint = {type(adjoint).__name__}()")
        self._etdrk4_only("with_adjoint")
        new = copy.copy(self)
        object.__setattr__(new, "method", ETDRK4(max_step_us=self.method.max_step_us, adjoint=adjoint))
        return new

    def _refuse_profiles(self, speed_rps, load_nm) -> None:
        """Speed or load profiles (one, or a list of them) under a method that does not take
        them, refused by name (`methods.SUPPORT`; a no-op under ETDRK4)."""
        for v, cls, name in ((speed_rps, SpeedProfile, "speed_rps"), (load_nm, LoadProfile, "load_nm")):
            if any(isinstance(x, cls) for x in (v if isinstance(v, (list, tuple)) else (v,))):
                refuse(self.method.name, "speed_profile", f"{name} (a {cls.__name__})")

    def _etdrk4_only(self, what: str) -> None:
        if not isinstance(self.method, ETDRK4):
            raise ValueError(f"{what} is an option of method ETDRK4, this Simulator's method is "
                             f"{type(self.method).__name__}")

    def with_system(self, system: System) -> "Simulator":
        """The same simulator on another assembled system of the same shapes (e.g. another
        GMS table or damping); the propagators are recomputed for it (traceable)."""
        if self.modal is not None:
            return eqx.tree_at(lambda s: (s.system, s.modal), self, (system, self.modal.with_system(system)))
        mats = etd_matrices(system, self.h, self.squarings)
        return eqx.tree_at(lambda s: (s.system, s.mats), self, (system, mats))

    # ---------------------------------------------------------------- checks
    def check_operating_point(self, speed_rps, load_nm):
        """Validate (speed [rps], load [N m]) on the host, numbers or profiles (their whole
        range; `limits.check_operating_point`), and that the tach channels' edges are at
        least 4 samples apart; returns them (numbers as floats)."""
        self._refuse_profiles(speed_rps, load_nm)
        speed, load = check_operating_point(self.train, self.fs_hz, speed_rps, load_nm)
        if self.modal is not None and speed > self.method.max_speed_rps:
            raise ValueError(f"speed_rps = {speed:g} is outside its valid range (0, {self.method.max_speed_rps:g}] "
                             f"rps (Modal max_speed_rps, the event bound)")
        top = speed.bounds_rps()[1] if isinstance(speed, SpeedProfile) else speed
        for nm in set(self.channel_names) & set(TACH_CHANNELS):
            dof = self.system.motor_dof if nm == "tach" else self.system.brake_dof
            rate = self.tach_pulses_per_rev * top * abs(float(self.system.speed_ratio[dof]))
            if 4 * rate > self.fs_hz:
                raise ValueError(f"tach_pulses_per_rev = {self.tach_pulses_per_rev} is outside its valid range "
                                 f"[1, {max(1, int(self.fs_hz / (4 * rate / self.tach_pulses_per_rev)))}] for "
                                 f"{nm!r} at fs_hz = {self.fs_hz:g} and {top:g} rps (4 samples per pulse)")
        return speed, load

    # ---------------------------------------------------------------- excitations
    def draw_excitations(self, keys, spec):
        """Batched excitations (one per stage, leading axis = draws) for typed keys (B,);
        stage j uses `gearjax.random.stage_keys(keys, j)`. None when the spec is ideal. The
        deviation conventions are the spec's, or (spec.conventions None) the stage's."""
        return train_excitations(self.train, keys, spec, self.n_per_mesh)

    # ---------------------------------------------------------------- core (pure)
    def __call__(self, speed_rps, load_nm, excitations=None):
        """Signals (n_channels, T) of one draw: pure and traceable (jit/vmap/grad).

        speed_rps [rps] and load_nm [N m]: scalars or a `SpeedProfile` / `LoadProfile`
        (validated by `simulate`, not here; profile time t = 0 at the start of the
        settling lead; a crowned mesh's loaded GMS is solved at the profile's mean torque);
        excitations: one per stage (an `AbstractExcitation`, e.g. `MeshExcitation`), or None for
        ideal gears. A non-finite speed or load number is refused: a ValueError when it
        is concrete, `eqx.error_if` when traced (an error, or NaNs under EQX_ON_ERROR=nan).
        Under a method other than ETDRK4 its solver runs the draw as a batch of one."""
        if self.modal is not None:
            self._refuse_profiles(speed_rps, load_nm)
            return self.modal(lead_axis(speed_rps), lead_axis(load_nm), lead_axis(excitations))[0]
        speed_rps = _finite("speed_rps", speed_rps, SpeedProfile)
        load_nm = _finite("load_nm", load_nm, LoadProfile)
        static_load = load_nm.mean_nm if isinstance(load_nm, LoadProfile) else load_nm
        system = self.system.at_load(static_load)
        exc = excitations if excitations is not None else (None,) * len(system.meshes)
        if any(f is not None for f in self.fault_forces):
            exc = tuple(e if f is None else f.with_other(e) for f, e in zip(self.fault_forces, exc))
        model = OdeModel(system=system, speed_hz=_operand(speed_rps, SpeedProfile),
                         load_nm=_operand(load_nm, LoadProfile), excitations=tuple(exc),
                         contact_loss=self.contact_loss, phase=self.phase)
        x0, v0 = static_equilibrium(model)
        q, fs_f = self.oversample, self.fs_hz * self.oversample
        t, yr = integrate(model, jnp.concatenate([x0, v0]), self.n_lead_fine / fs_f, fs_f, self.n_out_fine,
                          self.steps, mats=self.mats, adjoint=self.adjoint, relative=True)
        n = system.n
        acc = jax.vmap(model.acceleration)(t, yr)
        lin = acc @ self.rows.T
        if q > 1:                     # accelerations low-passed; the states at the output instants
            lin = decimate_centred(lin.T, q, (True,) * lin.shape[1], self.n_out).T
            t, yr = t[HALF_PERIODS * q::q][:self.n_out], yr[HALF_PERIODS * q::q][:self.n_out]
        ys = yr + jax.vmap(model.rigid_state)(t)        # absolute states (speeds, angles, mesh forces)
        out = []
        for nm in self.channel_names:
            if nm in self.linear_channels:
                out.append(lin[:, self.linear_channels.index(nm)])
            elif nm == "speed_in":
                out.append(ys[:, n + system.motor_dof] / (2 * jnp.pi))
            elif nm == "speed_out":
                out.append(ys[:, n + system.brake_dof] / (2 * jnp.pi))
            elif nm in TACH_CHANNELS:
                dof = system.motor_dof if nm == "tach" else system.brake_dof
                sign = jnp.sign(system.speed_ratio[dof])
                out.append(tach_voltage(sign * ys[:, dof] / (2 * jnp.pi), sign * ys[:, n + dof] / (2 * jnp.pi),
                                        self.tach_pulses_per_rev, self.fs_hz))
            else:
                kind, j = nm.rsplit("_", 1)
                st = jax.vmap(lambda tt, yy: model.mesh_forces(yy[:n], tt)[1][int(j)])(t, ys)
                out.append(st[2] if kind == "mesh_force" else st[1])
        return jnp.stack(out)

    # ---------------------------------------------------------------- jitted conveniences
    def run(self, speed_rps, load_nm, excitations=None):
        """Jitted `__call__` of one draw: array (n_channels, T). Numbers go in as float64
        arrays: `eqx.filter_jit` holds a Python float static, so each new speed or load
        would compile a program of its own."""
        if self.modal is not None:
            self._refuse_profiles(speed_rps, load_nm)
            return self.modal.run_batch(lead_axis(speed_rps), lead_axis(load_nm), lead_axis(excitations))[0]
        speed, load = _operand(speed_rps, SpeedProfile), _operand(load_nm, LoadProfile)
        _finite("speed_rps", speed, SpeedProfile)
        _finite("load_nm", load, LoadProfile)
        return _run_jit(self, speed, load, excitations)

    def run_batch(self, speed_rps, load_nm, excitations):
        """Jitted vmap of `__call__` over draws: speed/load (B,) numbers, one number or
        profile shared by every draw, or a list of B profiles (`speed.stack_profiles`);
        excitations with leading axis B (or None). Runs this Simulator's method."""
        if self.modal is not None:
            self._refuse_profiles(speed_rps, load_nm)
            lead = {np.shape(v)[0] for v in jax.tree_util.tree_leaves((speed_rps, load_nm, excitations))
                    if np.ndim(v)}
            if not lead:
                raise ValueError("run_batch needs a batch axis: per-draw speeds, loads or excitations")
            b = lead.pop()
            return self.modal.run_batch(np.broadcast_to(np.asarray(speed_rps, float), (b,)),
                                        np.broadcast_to(np.asarray(load_nm, float), (b,)), excitations)
        speed, sa = _batch_operand(speed_rps, SpeedProfile)
        load, la = _batch_operand(load_nm, LoadProfile)
        if sa is None and la is None and excitations is None:
            raise ValueError("run_batch needs a batch axis: per-draw speeds, loads or excitations")
        _finite("speed_rps", speed, SpeedProfile)
        _finite("load_nm", load, LoadProfile)
        return _run_batch_jit(self, speed, load, excitations, (sa, la))

    def simulate(self, speed_rps, load_nm, spec=None, seed: int = 0, draws: int = 1,
                 chunk: Optional[int] = None, excitations=None) -> SimResult:
        """Validated host-side run: `draws` draws of profile errors from `seed` (draw i uses
        `gearjax.random.draw_keys(seed, [i])`), or the given batched `excitations`;
        signals as numpy arrays. spec: `ProfileErrorSpec` (default: ideal gears).
        speed_rps / load_nm: numbers or profiles (shared by the draws); with a profile,
        `SimResult.speed_rps` is the mean speed over the kept record and `load_nm` the
        mean torque, the profiles' descriptions are in `meta`."""
        from ..mesh.deviations import ProfileErrorSpec

        speed, load = self.check_operating_point(speed_rps, load_nm)
        spec = ProfileErrorSpec.ideal() if spec is None else spec
        draws = _checks.integer("draws", draws, 1, None)
        check_seed(seed)
        chunk = draws if chunk is None else _checks.integer("chunk", chunk, 1, None)
        self.check_memory(draws, min(chunk, draws))
        if excitations is None:
            excitations = self.draw_excitations(draw_keys(seed, np.arange(draws)), spec)
        else:
            lead = {np.shape(v)[0] for e in excitations if e is not None for v in jax.tree_util.tree_leaves(e)}
            if lead != {draws}:
                raise ValueError(f"draws = {draws} does not match the excitations' batch axis {sorted(lead)} "
                                 f"(give one excitation per draw)")
        outs = []
        for a in range(0, draws, chunk):
            b = min(draws, a + chunk)
            if excitations is None:
                y = np.asarray(self.run(speed, load))[None].repeat(b - a, 0)
            else:
                e = jax.tree_util.tree_map(lambda v: v[a:b], excitations)
                y = np.asarray(self.run_batch(_per_draw(speed, b - a), _per_draw(load, b - a), e))
            outs.append(y)
        y = np.concatenate(outs, 0)
        ch = {nm: y[:, i, :] for i, nm in enumerate(self.channel_names)}
        steps = self.steps if self.modal is None else self.modal.st.S
        meta = {"settle_s": self.settle_s, "steps_per_sample": steps, "draws": draws, "seed": seed,
                "method": self.method.name}
        speed_f, load_f = speed, load
        if isinstance(speed, SpeedProfile):
            t = self.times()
            rev = np.asarray(speed.angle_rev(jnp.asarray([t[0], t[-1]])))
            speed_f = float((rev[1] - rev[0]) / (t[-1] - t[0]))
            meta["speed_profile"] = speed.describe()
        if isinstance(load, LoadProfile):
            load_f = float(load.mean_nm)
            meta["load_profile"] = load.describe()
        if set(self.channel_names) & set(TACH_CHANNELS):
            meta["tach_pulses_per_rev"] = self.tach_pulses_per_rev
        return SimResult(t=self.times(), channels=ch, fs_hz=self.fs_hz, speed_rps=speed_f, load_nm=load_f,
                         meta=meta)

    def check_memory(self, draws: int, batch: Optional[int] = None) -> None:
        """Refuse a request whose signals cannot fit in memory (before any computation)."""
        check_request_memory(self.system.n, self.n_out_fine, len(self.channel_names), draws, batch)


def train_excitations(train: TrainConfig, keys, spec, n_per_mesh: Optional[int] = None, stages=None):
    """`Simulator.draw_excitations` of a train (no Simulator needed): one batched excitation
    per stage (or per stage index in `stages`), stage j from `stage_keys(keys, j)`, tabulated
    at n_per_mesh points per mesh if given; None for an ideal spec."""
    from ..mesh.deviations import ProfileErrorSpec
    from ..mesh.excitation import draw_excitations

    if not isinstance(spec, ProfileErrorSpec):
        raise ValueError(f"spec must be a ProfileErrorSpec (ProfileErrorSpec.ideal() for ideal gears), "
                         f"got {type(spec).__name__}")
    if spec.is_ideal:
        return None
    out = []
    for j in (range(len(train.stages)) if stages is None else stages):
        st = train.stages[j]
        spec_j = spec if spec.conventions is not None else dataclasses.replace(spec, conventions=st.deviations)
        q = _quadrature(st.geometry, st.gms, spec.n_profile, spec_j.conventions)
        exc = draw_excitations(stage_keys(keys, j), st.geometry, spec_j, st.gms, quad=q)
        out.append(exc if n_per_mesh is None else _tabulate(exc, n_per_mesh))
    return tuple(out)


def _fault_force(stage, faults, n_phase: int):
    """The faults' displacement force of a stage as a `FaultForce` (None: no displacement,
    or no faults), looked up by the phase of the stage's profile-error convention
    (`DeviationConventions.excitation_phase`: the mesh phase, or the nominal one of the
    group's model under `bgu_spur_17_38`)."""
    if not faults:
        return None
    from ..mesh.faults import fault_force, faulty_gms
    from ..mesh.modulation import stage_lookup

    return fault_force(faulty_gms(stage.geometry, faults, stage.gms, n_phase), lookup=stage_lookup(stage))


def _check_grid(n_lead: int, n_out: int, steps: int, fs: float, q: int = 1) -> None:
    """Refuse grids that exceed int32 indexing (XLA) before anything is allocated."""
    total = (n_lead + n_out) * q * steps
    if total > MAX_SAMPLES:
        lim = MAX_SAMPLES // (q * steps)
        raise ValueError(f"duration_s + settle_s = {(n_lead + n_out) / fs:g} s is outside its valid range "
                         f"(0, {lim / fs:g}] s at fs_hz = {fs:g} (int32 step count)")


@eqx.filter_jit
def _run_jit(sim: Simulator, speed, load, excitations):
    return sim(speed, load, excitations)


@eqx.filter_jit
def _run_batch_jit(sim: Simulator, speed, load, excitations, axes=(0, 0)):
    return jax.vmap(lambda s, l, e: sim(s, l, e), in_axes=(axes[0], axes[1], 0))(speed, load, excitations)


def _finite(name: str, v, cls):
    """v (a number or array of them; a profile passes) refused when not finite: on the host
    (ValueError) when concrete, by `eqx.error_if` inside a traced program."""
    if isinstance(v, cls):
        return v
    if isinstance(v, jax.core.Tracer):
        a = jnp.asarray(v, jnp.float64)
        return eqx.error_if(a, ~jnp.all(jnp.isfinite(a)), f"{name} is not finite (NaN or inf)")
    a = np.asarray(v, np.float64)
    bad = ~np.isfinite(a)
    if bad.any():
        raise ValueError(f"{name} = {_checks.fmt(float(a[bad].flat[0]))} is not finite: a speed or load must be "
                         f"a finite number")
    return v


def _operand(v, cls):
    """A profile as is, a number as a float64 array (the scalar path as before)."""
    return v if isinstance(v, cls) else jnp.asarray(v, jnp.float64)


def _batch_operand(v, cls):
    """(operand, vmap axis): a shared profile or number (None), a list of profiles
    stacked (0), per-draw numbers (B,) as a float64 array (0)."""
    if isinstance(v, cls):
        return v, None
    if isinstance(v, (list, tuple)) and v and all(isinstance(p, cls) for p in v):
        return stack_profiles(v), 0
    a = jnp.asarray(v, jnp.float64)
    return a, (None if a.ndim == 0 else 0)


def _per_draw(v, b: int):
    """A profile (shared by the draws) or a number repeated b times."""
    return v if isinstance(v, (SpeedProfile, LoadProfile)) else jnp.full(b, v)


@eqx.filter_jit
def _tabulate_jit(exc, n_per_mesh):
    return jax.vmap(lambda e: e.tabulate(n_per_mesh))(exc)


def _tabulate(exc, n_per_mesh: int):
    """Batched MeshExcitation -> batched PeriodicForce over the hunting period."""
    return _tabulate_jit(exc, n_per_mesh)


_QUADS = BoundedCache(16)


def _quadrature(geometry, gms, n_profile: int, conventions):
    """Draw-independent excitation quadrature of a stage (a small bounded cache)."""
    from ..mesh.excitation import quadrature_for

    return _QUADS.get((geometry, gms, n_profile, conventions),
                      lambda: quadrature_for(geometry, gms, n_profile=n_profile, conventions=conventions))
