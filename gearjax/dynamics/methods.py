"""Methods: how a simulation problem is solved, as values (`ETDRK4()`, `Modal()`).

The problem is a `Simulator` (the assembled system, the time grid, the channel map, the
faults' forces); a method is passed to it (`Simulator(train, ..., method=Modal())`), to a
dataset spec (`method = "modal"`), to the calibration (`method = "etdrk4"`) and to the
CLI (`--method`). `method.bind(sim)` returns the method's solver of that problem, an
`AbstractSolver`: one batched call `solver(speeds (B,), loads (B,), excitations, gms,
exc_events) -> (B, n_channels, n_out)`, pure and traceable, with `run_batch` (validated,
jitted), `with_system` and `with_damping`; so the dataset lanes, the CLI and the
calibration have one code path whichever method runs.

What each method supports is one table (`SUPPORT`, printed by `gearjax info --methods`):
a feature a method does not support is refused by name before any work (in
`Simulator.__init__`, in `Simulator.check_operating_point` for profiles, in the dataset
spec's validation for random fault sizes and precision), never switched silently.
docs/performance.md has each method's accuracy and speed.
"""
from __future__ import annotations

import abc
import typing
from typing import ClassVar, Optional

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from .. import _checks
from .assembly import with_damping

__all__ = ["AbstractMethod", "ETDRK4", "Modal", "AbstractSolver", "ETDRK4Solver", "SUPPORT", "FEATURES",
           "METHODS", "method_named", "support_table", "refuse", "lead_axis", "check_adjoint"]

#: the features of the support table, in its order: name -> what it is
FEATURES = {
    "float64": "float64 state and outputs",
    "float32": "float32 state and outputs (dataset precision = 'float32')",
    "reverse_mode": "jax.grad through the solve",
    "forward_mode": "jax.jvp / jacfwd through the solve (diffrax.ForwardMode)",
    "profile_errors": "profile-error, eccentricity and pitch excitations",
    "fixed_faults": "tooth faults of fixed sizes (Simulator(faults=...))",
    "random_fault_sizes": "per-draw faulty GMS tables (dataset faults with random sizes)",
    "per_draw_systems": "per-draw damping, rig stiffness and geometry (with_system under vmap)",
    "two_stage": "trains of two or more stages",
    "crowning": "crowned pairs (the loaded GMS)",
    "oversample": "integration on a finer grid with the anti-alias low-pass",
    "speed_channels": "speed_in / speed_out, mesh_force_j and dte_j channels",
    "speed_profile": "speed profiles (run-up, table, fluctuating) and load profiles",
    "contact_loss": "the mesh force clipped at separation",
    "moving_load_centre": "load_centre = 'moving' (tilt stiffness along the contact lines)",
    "through_face_bgu": "FaceFault(contact='bgu'): the group's turning line of action",
    "tach_channels": "tach / tach_out channels",
}

_NOT_RANK_ONE = "the modal method's mesh coupling is rank one along a fixed h0 per row"
#: per method, per feature: "" (supported) or why it is not (the refusal's reason)
SUPPORT = {
    "etdrk4": {
        "float32": "ETDRK4 runs in float64 only (its propagators' accuracy)",
        "random_fault_sizes": "ETDRK4 takes the faulty GMS from its assembled system: a per-draw table needs "
                              "a system per draw (with_system), not a BatchedGMS",
    },
    "modal": {
        "forward_mode": "the modal solve is differentiated in reverse mode only (RecursiveCheckpointAdjoint)",
        "speed_profile": "the modal method's mesh phase and forcing assume a constant speed and load per draw "
                         "(issue 39)",
        "contact_loss": "the clipped mesh force is not linear in the state",
        "moving_load_centre": _NOT_RANK_ONE + "; the moving centre changes the coupling's direction",
        "through_face_bgu": _NOT_RANK_ONE + "; the group's through-face convention turns the line of action",
        "tach_channels": "the modal method does not carry the shafts' absolute angles per sample",
    },
}


def support_table() -> list:
    """Rows (feature, description, {method: reason or ""}) of the support table."""
    return [(f, d, {m: SUPPORT[m].get(f, "") for m in METHODS}) for f, d in FEATURES.items()]


def refuse(method: str, feature: str, what: str) -> None:
    """Raise the support table's refusal of `feature` by `method` if it has one. what: the
    user's input that asks for it (named in the message)."""
    reason = SUPPORT[method].get(feature, "")
    if reason:
        raise ValueError(f"{what} is not supported by method {method!r} ({FEATURES[feature]}: {reason}); "
                         f"methods that support it: "
                         f"{', '.join(m for m in METHODS if not SUPPORT[m].get(feature)) or 'none'}")


def check_adjoint(adjoint) -> None:
    """None or a diffrax adjoint, else a ValueError naming the parameter."""
    if adjoint is not None and not isinstance(adjoint, diffrax.AbstractAdjoint):
        raise ValueError(f"adjoint must be a diffrax adjoint (e.g. diffrax.ForwardMode()), got "
                         f"{type(adjoint).__name__}")


class AbstractMethod(eqx.Module):
    """How a `Simulator`'s problem is solved: a value with its options, validated in its
    constructor; `bind(sim)` gives its `AbstractSolver` of that problem."""

    name: ClassVar[str]

    @abc.abstractmethod
    def bind(self, sim) -> "AbstractSolver":
        """The solver of `sim` (a `Simulator`), refusing what this method does not support."""

    def supports(self, feature: str) -> bool:
        return not SUPPORT[self.name].get(feature, "")


@typing.final
class ETDRK4(AbstractMethod):
    """Exponential time differencing RK4 on the full state (Cox & Matthews 2002, Eqs.
    26-29; `gearjax.dynamics.etdrk4`), diffrax-driven: every feature of the model.

    max_step_us: the largest internal step [us] (default 10: halving it changes the RMS by
    ~0.1 %); adjoint: how diffrax differentiates the solve (None: reverse mode,
    `diffrax.ForwardMode()`: forward mode)."""

    name: ClassVar[str] = "etdrk4"
    max_step_us: float = eqx.field(static=True, default=10.0)
    adjoint: Optional[diffrax.AbstractAdjoint] = eqx.field(static=True, default=None)

    def __check_init__(self):
        _checks.number("max_step_us", self.max_step_us, 0.01, 1000.0, unit="us")
        check_adjoint(self.adjoint)

    def bind(self, sim) -> "ETDRK4Solver":
        return ETDRK4Solver(sim=sim)


@typing.final
class Modal(AbstractMethod):
    """The modal method (`gearjax.dynamics.modal`): exact per-mode propagators, rank-one
    mesh coupling per row, engagement jumps located inside the step; the fast batched
    path. Options as `ModalSolver` (None: its defaults from the grid and the GMS):
    steps_per_sample, n_sub, block, blocks_per_step, dtype ("float64" or "float32"),
    excitation_table ("auto", None or points per mesh), max_speed_rps (the event bound)."""

    name: ClassVar[str] = "modal"
    steps_per_sample: Optional[int] = eqx.field(static=True, default=None)
    n_sub: Optional[int] = eqx.field(static=True, default=None)
    block: Optional[int] = eqx.field(static=True, default=None)
    blocks_per_step: int = eqx.field(static=True, default=32)
    dtype: str = eqx.field(static=True, default="float64")
    excitation_table: typing.Any = eqx.field(static=True, default="auto")
    max_speed_rps: float = eqx.field(static=True, default=100.0)

    def __check_init__(self):
        _checks.choice("dtype", self.dtype, ("float64", "float32"))
        _checks.number("max_speed_rps", self.max_speed_rps, 0.0, 1000.0, lo_open=True, unit="rps")
        for nm, lo, hi in (("steps_per_sample", 1, 1000), ("n_sub", 2, 256), ("block", 1, 100_000)):
            if getattr(self, nm) is not None:
                _checks.integer(nm, getattr(self, nm), lo, hi)
        _checks.integer("blocks_per_step", self.blocks_per_step, 1, 100_000)

    def bind(self, sim):
        from .modal import ModalSolver

        return ModalSolver(sim, steps_per_sample=self.steps_per_sample, n_sub=self.n_sub, block=self.block,
                           dtype=self.dtype, excitation_table=self.excitation_table,
                           max_speed_rps=self.max_speed_rps, blocks_per_step=self.blocks_per_step)


METHODS = {"etdrk4": ETDRK4, "modal": Modal}


def method_named(name: str, **options) -> AbstractMethod:
    """The method of a name ("etdrk4", "modal") with its options (dataset specs, the CLI)."""
    _checks.choice("method", name, tuple(METHODS))
    return METHODS[name](**options)


class AbstractSolver(eqx.Module):
    """A method's solver of one problem: the batched call and its variants."""

    @abc.abstractmethod
    def __call__(self, speed_rps, load_nm, excitations=None, gms=None, exc_events=None):
        """Signals (B, n_channels, n_out): pure, traceable."""

    @abc.abstractmethod
    def run_batch(self, speed_rps, load_nm, excitations=None, gms=None):
        """Validated on the host and jitted `__call__`."""

    @abc.abstractmethod
    def with_system(self, system) -> "AbstractSolver":
        """The same solver on another system of the same structure (traceable)."""

    @abc.abstractmethod
    def aligned(self, system):
        """A concrete system made ready for `with_system` (host side)."""

    @abc.abstractmethod
    def check_inputs(self, speed_rps, load_nm, excitations=None) -> tuple:
        """Host-side validation of a batch."""

    @abc.abstractmethod
    def resolve_tables(self, excitations) -> tuple:
        """The batched excitations as this solver looks them up."""

    def with_damping(self, zeta, rig) -> "AbstractSolver":
        """`with_system` for modal damping zeta (rig: the train's), traceable."""
        return self.with_system(with_damping(self.system, rig, zeta))


def lead_axis(tree):
    """A pytree (or None) with a leading batch axis of one added to every leaf."""
    return jax.tree_util.tree_map(lambda v: jnp.asarray(v)[None], tree)


def _refuse_tables(gms) -> None:
    """ETDRK4 takes each draw's GMS from its system: per-draw tables are refused by name."""
    if gms is not None and any(g is not None for g in gms):
        refuse("etdrk4", "random_fault_sizes", "gms (per-draw GMS tables)")


@typing.final
class ETDRK4Solver(AbstractSolver):
    """`ETDRK4`'s solver: the Simulator's own integration, vmapped over the draws."""

    sim: typing.Any

    def __check_init__(self):
        if not isinstance(self.sim.method, ETDRK4):
            raise ValueError(f"ETDRK4Solver needs a Simulator of method ETDRK4, got {type(self.sim.method).__name__}")

    @property
    def system(self):
        return self.sim.system

    def __call__(self, speed_rps, load_nm, excitations=None, gms=None, exc_events=None):
        _refuse_tables(gms)
        sim = self.sim
        return jax.vmap(lambda s, l, e: sim(s, l, e))(speed_rps, load_nm, excitations)

    def run_batch(self, speed_rps, load_nm, excitations=None, gms=None):
        _refuse_tables(gms)
        return self.sim.run_batch(speed_rps, load_nm, excitations)

    def with_system(self, system) -> "ETDRK4Solver":
        return ETDRK4Solver(sim=self.sim.with_system(system))

    def aligned(self, system):
        return system

    def check_inputs(self, speed_rps, load_nm, excitations=None) -> tuple:
        return speed_rps, load_nm

    def resolve_tables(self, excitations) -> tuple:
        return tuple(excitations)
