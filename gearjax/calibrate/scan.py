"""Profile scan of the loss over geometry overrides (`CalibrationConfig.geometry`).

The geometry enters the model nonlinearly (the GMS, the mesh vectors, the masses, the
profile-error quadrature), so it is scanned on a grid rather than descended: at each
grid point the problem is rebuilt for that geometry on one compiled program
(`CalibrationProblem.with_geometry`; the squaring counts are the largest of the grid's
systems, `common_template`) and the loss is minimised over the parameters that cost no
solves (gains, error scales, torques, noise floors) at fixed damping: the profile likelihood of the
geometry (Pawitan, In All Likelihood, OUP 2001, Sec. 3.4). Its curvature along an axis
says how well the data determine that dimension. Gradients with respect to the geometry
exist (`gearjax.dynamics.traced_geometry`), but the sampled GMS and excitation tables
make the loss piecewise smooth in it (docs/calibration.md), which a grid does not mind.
"""
from __future__ import annotations

import itertools
import time

import jax.numpy as jnp
import numpy as np
import pandas as pd

from .optimise import _inner
from .problem import CalibrationProblem, common_template

__all__ = ["geometry_grid", "scan_geometry"]


def geometry_grid(**axes) -> list:
    """Every combination of the axes' values: geometry_grid(module_mm=(2, 3),
    helix_angle_deg=(10, 20)) -> [{"module_mm": 2, "helix_angle_deg": 10}, ...]."""
    names = list(axes)
    return [dict(zip(names, (float(v) for v in vals))) for vals in itertools.product(*(axes[n] for n in names))]


def scan_geometry(problem: CalibrationProblem, grid: list, u=None, starts=None):
    """(table, best problem, best u): the loss at each geometry of `grid` (dicts of
    overrides), minimised over the parameters other than damping from u (default the
    problem's start) with the damping entries of u held. starts: dicts of parameter
    values (name -> value) that replace those of u, one inner minimisation from each, the
    best kept (a multi-start for a multimodal parameter such as a path's resonance
    frequency; they cost no solves). The table has a row per grid point: the geometry,
    loss, the RMS part of the loss, the profiled parameter values and wall_s."""
    u = jnp.asarray(problem.u0 if u is None else u)
    x = np.asarray(problem.to_x(u))
    us = []
    for s in starts or [{}]:
        bad = sorted(set(s) - set(problem.names))
        if bad:
            raise ValueError(f"starts: {bad[0]!r} is not a free parameter; free: {', '.join(problem.names)}")
        for n, v in s.items():
            i = problem.names.index(n)
            if not problem.params.lo[i] < v < problem.params.hi[i]:
                raise ValueError(f"starts: {n} = {v:g} is outside its bounds ({problem.params.lo[i]:g}, "
                                 f"{problem.params.hi[i]:g})")
        us.append(problem.to_u(np.array([s.get(n, x[i]) for i, n in enumerate(problem.names)])))
    sims = [problem.simulator_for(g) for g in grid]
    template = common_template(problem.basis.sim, sims)
    damping = problem.params.index("damping")
    others = tuple(i for i in range(len(problem.names)) if i not in damping)
    rows, best = [], (np.inf, None, None)
    for g, sim in zip(grid, sims):
        t0 = time.perf_counter()
        p = problem.with_geometry(g, template, sim)
        st = p.gram(u)
        uf, val = min((_inner(p.objective, us_, st, others)[:2] for us_ in us), key=lambda t: float(t[1]))
        r = np.asarray(p.objective.residuals(uf, st))
        n = p.objective.n_rms
        values = {k: float(v) for k, v in p.params.values(uf).items()}
        rows.append({**g, "loss": float(val), "rms_loss": float(np.sum(r[:n] ** 2) / n), **values,
                     "wall_s": time.perf_counter() - t0})
        if float(val) < best[0]:
            best = (float(val), p, uf)
    return pd.DataFrame(rows), best[1], best[2]
