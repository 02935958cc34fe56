"""Profile scan of the loss over geometry overrides (`CalibrationConfig.geometry`).

The geometry enters the model nonlinearly (the GMS, the mesh vectors, the masses, the
profile-error quadrature), so it is scanned on a grid rather than descended: at each
grid point the problem is rebuilt for that geometry on one compiled program
(`CalibrationProblem.with_geometry`; the squaring counts are the largest of the grid's
systems, `common_template`, and so are the tooth pairs its excitations check per instant,
`common_pairs`) and the loss is minimised over the parameters that cost no
solves (gains, error scales, torques, noise floors) at fixed damping: the profile likelihood of the
geometry (Pawitan, In All Likelihood, OUP 2001, Sec. 3.4). Its curvature along an axis
says how well the data determine that dimension. Gradients with respect to the geometry
exist (`gearjax.dynamics.traced_geometry`), but the sampled GMS and excitation tables
make the loss piecewise smooth in it (docs/calibration.md), which a grid does not mind.
"""
from __future__ import annotations

import dataclasses
import itertools
import time

import jax.numpy as jnp
import numpy as np
import pandas as pd

from .optimise import inner_fit
from .problem import CalibrationProblem, common_pairs, common_template

__all__ = ["geometry_grid", "scan_geometry"]


def geometry_grid(**axes) -> list:
    """Every combination of the axes' values: geometry_grid(module_mm=(2, 3),
    helix_angle_deg=(10, 20)) -> [{"module_mm": 2, "helix_angle_deg": 10}, ...]."""
    names = list(axes)
    return [dict(zip(names, (float(v) for v in vals))) for vals in itertools.product(*(axes[n] for n in names))]


def _speed_positions(problem: CalibrationProblem, sub: CalibrationProblem) -> list:
    """Positions of sub's speeds among problem's (sub must share the basis numerics)."""
    missing = sorted(set(sub.targets.speeds) - set(problem.targets.speeds))
    if missing:
        raise ValueError(f"subsets: speed {missing[0]:g} rps is not among the problem's speeds "
                         f"{', '.join(f'{v:g}' for v in problem.targets.speeds)}")
    if dataclasses.replace(sub.config, geometry=None) != dataclasses.replace(problem.config, geometry=None) \
            or sub.names != problem.names:
        raise ValueError("subsets: a subset problem must have the same configuration and free parameters "
                         "as the problem")
    return [problem.targets.speeds.index(v) for v in sub.targets.speeds]


def scan_geometry(problem: CalibrationProblem, grid: list, u=None, starts=None, subsets=()):
    """(table, best problem, best u): the loss at each geometry of `grid` (dicts of
    overrides), minimised over the parameters other than damping from u (default the
    problem's start) with the damping entries of u held. starts: dicts of parameter
    values (name -> value) that replace those of u, one inner minimisation from each, the
    best kept (a multi-start for a multimodal parameter such as a path's resonance
    frequency; they cost no solves). The table has a row per grid point: the geometry,
    loss, the RMS part of the loss, the profiled parameter values and wall_s.

    subsets: problems of the same configuration on a subset of the measured speeds (e.g.
    leave-one-speed-out), scanned on the same solves (the problem's statistics at their
    speeds, `Spectra.at_speeds`: the numbers their own solves would give); then a list of
    (table, best problem, best u), the problem's first, one per subset after it."""
    probs = [problem, *subsets]
    pos = [None] + [_speed_positions(problem, q) for q in subsets]
    us = [q.start_points(jnp.asarray(q.u0 if u is None else u), starts) for q in probs]
    u = jnp.asarray(problem.u0 if u is None else u)                  # its damping: the solves
    sims = [problem.simulator_for(g) for g in grid]
    template = common_template(problem.basis.sim, sims)
    damping = problem.params.index("damping")
    others = tuple(i for i in range(len(problem.names)) if i not in damping)
    rows, best = [[] for _ in probs], [(np.inf, None, None) for _ in probs]
    t_build = time.perf_counter()
    at = common_pairs([problem.with_geometry(g, template, sim) for g, sim in zip(grid, sims)])
    t_build = (time.perf_counter() - t_build) / len(grid)
    for j, g in enumerate(grid):
        t0 = time.perf_counter() - t_build
        st_all = at[j].gram(u)
        for k, (q, idx) in enumerate(zip(probs, pos)):
            st = st_all if idx is None else st_all.at_speeds(idx)
            uf, val = min((inner_fit(q.objective, us_, st, others)[:2] for us_ in us[k]), key=lambda t: float(t[1]))
            r = np.asarray(q.objective.residuals(uf, st))
            n = q.objective.n_rms
            values = {k_: float(v) for k_, v in q.params.values(uf).items()}
            rows[k].append({**g, "loss": float(val), "rms_loss": float(np.sum(r[:n] ** 2) / n), **values,
                            "wall_s": time.perf_counter() - t0})
            if float(val) < best[k][0]:
                best[k] = (float(val), j, uf)
    out = [(pd.DataFrame(r), q.with_geometry(grid[j], template, sims[j]), uf)      # the geometry's own basis
           for q, r, (_, j, uf) in zip(probs, rows, best)]
    return out if subsets else out[0]
