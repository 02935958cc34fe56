"""`CalibrationProblem`: measured targets + parameters + basis, and the jitted loss.

The loss of the unconstrained vector u (order `problem.names`) runs the basis solves for
the damping part of u (`Basis.stats`) and evaluates the `Objective`; `value_and_grad`
chains the objective's gradient w.r.t. (u, spectra) with the VJP of the basis statistics
(reverse mode through the solves). The jitted functions take the problem's pytrees as
arguments, so problems of the same structure (another table of the same layout,
`with_measured`, the CLI) reuse the compiled code.
"""
from __future__ import annotations

import copy
import dataclasses
from typing import Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .basis import basis_stats, basis_stats_vjp, build_basis
from .config import CalibrationConfig, train_for
from .loss import Objective, objective_value_and_grad
from .parameters import ERROR_TERMS, Parameters, expand_free
from .targets import Targets, load_measured

__all__ = ["CalibrationProblem"]


def _channels(cfg: CalibrationConfig, train, df) -> tuple:
    """The configured channels, else the preset's default channels in the table (else all)."""
    from ..dynamics.simulate import default_channels

    if cfg.channels is not None:
        return tuple(cfg.channels)
    have = set(df["channel"])
    return tuple(c for c in default_channels(train) if c in have) or tuple(sorted(have))


def _simulator(cfg: CalibrationConfig, train, channels: tuple):
    """The basis simulator of a configuration (phase "nominal": smooth in the parameters)."""
    from ..dynamics.methods import ETDRK4, method_named
    from ..dynamics.simulate import Simulator

    method = ETDRK4(max_step_us=cfg.max_step_us) if cfg.solution_method == "etdrk4" \
        else method_named(cfg.solution_method)
    return Simulator(train, fs_hz=cfg.fs_hz, duration_s=cfg.duration_s, settle_s=cfg.settle_s,
                     channels=channels, phase="nominal", oversample=cfg.oversample, method=method)


def common_template(template, simulators):
    """`template` with the largest squaring counts of itself and `simulators` (unchanged
    when it already has them): one compiled program then serves all their systems
    (`Simulator.with_squarings`)."""
    if template.modal is not None:
        # the modal method's static plan (excited modes, GMS jump cells, event bounds) must be
        # the template's for its program to serve another system
        for s in simulators:
            if s.modal.st != template.modal.st:
                raise ValueError("geometry: under solution_method 'modal' every geometry must keep the "
                                 "template's modal plan (excited modes, GMS jump cells); this one does not, "
                                 "use solution_method 'etdrk4'")
        return template
    sq = tuple(max(counts) for counts in zip(template.squarings, *(s.squarings for s in simulators)))
    return template if sq == template.squarings else template.with_squarings(sq)


def common_pairs(problems: list) -> list:
    """`problems` with their basis excitations checking the largest number of tooth pairs
    per instant of any of them, stage by stage (`MeshExcitation.n_pairs`, static: it sets
    the compiled program's shapes). The extra pairs are outside contact at every instant
    and add zeros, so the statistics are unchanged but for round-off
    (docs/calibration.md); one compiled program serves geometries of
    different contact ratios (as `common_template` for the squaring counts)."""
    stages = [q.basis.excitations for q in problems]
    n = [max((e[j].n_pairs for e in stages if e[j] is not None), default=0) for j in range(len(stages[0]))]
    out = []
    for q in problems:
        exc = tuple(e if e is None or e.n_pairs == k else dataclasses.replace(e, n_pairs=k)
                    for e, k in zip(q.basis.excitations, n))
        new = copy.copy(q)
        new.basis = dataclasses.replace(q.basis, excitations=exc)
        out.append(new)
    return out


def _held_torques(cfg: CalibrationConfig, labels: tuple) -> dict:
    """label -> torque [N m] of the labels whose torque is held (free torque only)."""
    if "torque" not in cfg.free:
        return {}
    for lab in cfg.hold_torques:
        if lab not in labels:
            raise ValueError(f"hold_torques: label {lab!r} is not in the table; labels: {', '.join(labels)}")
    if set(labels) <= set(cfg.hold_torques):
        raise ValueError("hold_torques: every label is held; free torque needs at least one label that is not")
    return {lab: float(cfg.torques[lab]) for lab in cfg.hold_torques}


class CalibrationProblem:
    """Measured targets (`targets`), free parameters (`params`), basis solves (`basis`)
    and the loss (`objective`) of a configuration; `n_solves` counts the single-draw
    simulations run so far (line searches approximately)."""

    def __init__(self, measured, config: CalibrationConfig = CalibrationConfig()):
        from ..mesh.deviations import ProfileErrorSpec

        cfg = config.check()
        train = train_for(cfg.preset, cfg.damping_frame, cfg.geometry)
        spec = ProfileErrorSpec(grade=cfg.grade, source=cfg.source)
        df = load_measured(measured, cfg.channels, cfg.orders)
        chans = _channels(cfg, train, df)
        targets = Targets.from_table(df, chans, cfg.orders, cfg.torques, free_torque="torque" in cfg.free,
                                     rms_without=cfg.rms_without_orders)
        held = _held_torques(cfg, targets.labels)
        names = expand_free(cfg.free, chans, tuple(lab for lab in targets.labels if lab not in held),
                            cfg.damping_groups)
        params = Parameters.build(names, cfg.start, cfg.bounds, default_start=targets.torque_start(cfg.torques))
        sim = _simulator(cfg, train, chans)
        for s in targets.speeds:
            sim.check_operating_point(s, 0.0)
        n_modes = len(sim.natural_frequencies_hz)
        if cfg.damping_groups > n_modes:
            raise ValueError(f"damping_groups = {cfg.damping_groups} is outside its valid range [1, {n_modes}]")
        self.config = cfg
        self.damping_frame = train.rig.damping_frame
        self.targets = targets
        self.params = params
        self.split_terms = any(t in cfg.free for t in ERROR_TERMS)
        self.basis = build_basis(sim, targets.speeds, spec, cfg.draws, cfg.seed, self.split_terms, cfg.band_hz,
                                 cfg.orders)
        self.held_torques = held
        self.objective = Objective(targets, params, self.split_terms, cfg.order_weight, held)
        self.spec = spec
        self.n_solves = 0

    # ------------------------------------------------------------ views
    @property
    def names(self) -> tuple:
        return self.params.names

    @property
    def channels(self) -> tuple:
        return self.targets.channels

    @property
    def points(self):
        return self.targets.points

    @property
    def u0(self):
        return self.params.u0

    def to_u(self, x):
        return self.params.to_u(x)

    def start_points(self, u, starts) -> list:
        """The u of each start (dicts name -> value replacing those of u; None or []: u
        itself), checked against the free parameters and their bounds."""
        x = np.asarray(self.to_x(u))
        us = []
        for s in starts or [{}]:
            bad = sorted(set(s) - set(self.names))
            if bad:
                raise ValueError(f"starts: {bad[0]!r} is not a free parameter; free: {', '.join(self.names)}")
            for n, v in s.items():
                i = self.names.index(n)
                if not self.params.lo[i] < v < self.params.hi[i]:
                    raise ValueError(f"starts: {n} = {v:g} is outside its bounds ({self.params.lo[i]:g}, "
                                     f"{self.params.hi[i]:g})")
            us.append(self.to_u(np.array([s.get(n, x[i]) for i, n in enumerate(self.names)])))
        return us

    def to_x(self, u):
        return self.params.to_x(u)

    def with_measured(self, measured) -> "CalibrationProblem":
        """A copy with other measured targets at the same speeds, load labels and channels
        (reuses the basis and the compiled loss; for synthetic studies and resampling)."""
        cfg = self.config
        df = load_measured(measured, self.channels, cfg.orders)
        targets = Targets.from_table(df, self.channels, cfg.orders, cfg.torques, free_torque="torque" in cfg.free,
                                     rms_without=cfg.rms_without_orders)
        if targets.speeds != self.targets.speeds or targets.labels != self.targets.labels:
            raise ValueError("with_measured: speeds and load labels must match the problem's")
        new = copy.copy(self)
        new.targets, new.n_solves = targets, 0
        new.objective = Objective(targets, self.params, self.split_terms, cfg.order_weight, self.held_torques)
        return new

    def simulator_for(self, geometry: Optional[dict]):
        """The basis simulator of this problem's numerics for other geometry overrides
        (`CalibrationConfig.geometry`), built on the host (not yet on this problem's program)."""
        cfg = dataclasses.replace(self.config, geometry=geometry).check()
        return _simulator(cfg, train_for(cfg.preset, cfg.damping_frame, cfg.geometry), self.channels)

    def with_geometry(self, geometry: Optional[dict], template=None, simulator=None) -> "CalibrationProblem":
        """A copy for other geometry overrides (applied to every stage): its own assembly and
        profile-error draws (same keys), solved on `template` (a Simulator of this problem's
        structure, default this problem's, widened to enough squarings by `common_template`)
        so that the compiled basis and loss are reused. simulator: the geometry's own
        `simulator_for(geometry)` when already built. The copy's `basis.sim` keeps the
        template's static train (it only checks and draws; the draws here are the own one's)."""
        cfg = dataclasses.replace(self.config, geometry=geometry).check()
        own = self.simulator_for(geometry) if simulator is None else simulator
        template = common_template(self.basis.sim if template is None else template, [own])
        basis = build_basis(own, self.targets.speeds, self.spec, cfg.draws, cfg.seed, self.split_terms,
                            cfg.band_hz, cfg.orders)
        new = copy.copy(self)
        new.config, new.n_solves = cfg, 0
        new.basis = eqx.tree_at(lambda b: b.sim, basis, template.with_system(template.solver.aligned(own.system)))
        return new

    # ------------------------------------------------------------ evaluations (counted)
    def gram(self, u):
        """Basis statistics (`Spectra`) for the damping part of u (runs the basis solves)."""
        self.n_solves += self.basis.solves
        return basis_stats(self.basis, self.params.damping(jnp.asarray(u)))

    def gram_vjp(self, u, cotangent):
        """d <cotangent, spectra> / du (nonzero in the damping entries only)."""
        self.n_solves += 2 * self.basis.solves
        d, back = jax.vjp(self.params.damping, jnp.asarray(u))
        return back(basis_stats_vjp(self.basis, d, cotangent))[0]

    def loss(self, u):
        """Loss of u (runs the basis solves)."""
        u = jnp.asarray(u)
        return self.objective.loss(u, self.gram(u))

    def value_and_grad(self, u):
        """Loss and d loss / du: through the basis statistics by their VJP."""
        u = jnp.asarray(u)
        val, (gu, gst) = objective_value_and_grad(self.objective, u, self.gram(u))
        return val, gu + self.gram_vjp(u, gst)

    def residuals(self, u):
        u = jnp.asarray(u)
        return self.objective.residuals(u, self.gram(u))
