"""How far the pointwise geometry gradient through the solver can be trusted (issue 17 item 1;
docs/calibration.md, "Method": the gradients through the solver).

Usage: python studies/geometry_gradients.py [--params module_mm,helix_angle_deg] [--half-width 2e-3]
       [--points 9] [--configs default,refined] [--grade 7] [--channel mesh_force_0] [--fd-steps 1e-4,1e-3]
       [--solver simulator|modal] [--freeze-modes] [--load-nm 10]

khk with tip relief, ideal gears (--grade G: 2 DIN G draws, their excitation traced by
`geometry_excitations`, the RMS averaged over the draws), 40 rps, 10 N m (--load-nm), the RMS (standard
deviation) of a channel (--channel: default the vertical acceleration; "mesh_force_0" the
mesh force, "dte_0" the transmission error) over 0.01 s at 40 kHz after 0.01 s of settling
(`Simulator(phase="nominal")`). Each geometry parameter p
is set to p0 (1 + u) through `with_geometry`, and the RMS is evaluated on a sweep of u over
[-w, w]. Printed per discretisation and parameter:

- ad: d RMS / d u at u = 0 by forward-mode AD (`Simulator(adjoint=diffrax.ForwardMode())`);
- fd_<h>: Richardson central differences at each step h of --fd-steps (tests/_fd.py's rule);
- slope: the linear coefficient of a least-squares quadratic over the sweep (the
  derivative of the model smoothed over the sweep's width);
- rough: the sweep's RMS residual from that quadratic, relative to |slope| w;
- noise: the spread (max - min) of the RMS over u = 0, 1e-10, ..., 4e-10, relative to the
  RMS: the solver's round-off floor in the geometry, which sets the smallest useful FD step.

--solver: "simulator" (the `Simulator`'s ETDRK4 in absolute coordinates; AD in forward mode)
or "modal" (`ModalSolver`, about the rigid rotation; AD in reverse mode, its custom VJP).
--freeze-modes (simulator; pressure angle and tip relief only, which leave the masses as they
are): keep the nominal geometry's modes, damping and so propagators (a diagnostic: the noise
floor was the propagators' round-off acting on the absolute rotations, before the Simulator
integrated about the rigid rotation; docs/calibration.md).

The discretisations: "default" (512 GMS phases per mesh, steps of at most 10 us: the
Simulator's defaults) and "refined" (4096 phases, 1 us). The GMS tables hold cell means
(`GMSOptions(sampling="cell")`), which move continuously with the contact boundaries; what
is left rough is the solver's discretisation (unresolved high modes at 10 us) and the cell
means' second derivative, which jumps where a kink of the slice stiffness crosses a cell edge
(docs/calibration.md). AD is the exact derivative of the discrete
model at the point; where the roughness is large, that derivative is not the continuous
model's.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "benchmarks"))   # _bench

CONFIGS = {"default": dict(n_phase=512, max_step_us=10.0), "refined": dict(n_phase=4096, max_step_us=1.0)}


def _richardson(fn, h):
    cd = lambda s: (fn(s) - fn(-s)) / (2 * s)     # noqa: E731
    return (4 * cd(h / 2) - cd(h)) / 3


def sweep(config: str, params, half_width: float, points: int, grade=None, channel: str = "vertical",
          fd_steps=(1e-4,), solver: str = "simulator", freeze: bool = False, load_nm: float = 10.0) -> list[dict]:
    import diffrax
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    from gearjax import Simulator, get_train
    from gearjax.dynamics.modal import ModalSolver
    from gearjax.dynamics.traced_geometry import geometry_excitations, with_geometry
    from gearjax.mesh.deviations import ProfileErrorSpec
    from gearjax.random import draw_keys

    train = get_train("khk", tip_relief=True)
    cfg = train.stages[0].geometry
    sim = Simulator(train, fs_hz=40_000.0, duration_s=0.01, settle_s=0.01, channels=(channel,), phase="nominal",
                    adjoint=diffrax.ForwardMode(), **CONFIGS[config])
    modal = ModalSolver(sim) if solver == "modal" else None
    nominal = sim.system

    def solve(system, exc=None):
        if modal is None:
            return sim.with_system(system)(40.0, load_nm, exc)[0]
        return modal.with_system(system)(jnp.array([40.0]), jnp.array([load_nm]),
                                         None if exc is None else tuple(jax.tree_util.tree_map(lambda a: a[None], e)
                                                                        for e in exc))[0, 0]

    def geometry(vals):
        s = with_geometry(nominal, train, **vals)
        if freeze:
            s = eqx.tree_at(lambda x: (x.C, x.modal_omega, x.modal_phi, x.modal_c), s,
                            (nominal.C, nominal.modal_omega, nominal.modal_phi, nominal.modal_c))
        return s

    keys = draw_keys(3, np.arange(2))

    def rms(name, u):
        vals = {name: getattr(cfg, name) * (1.0 + u)}
        s = geometry(vals)
        if grade is None:
            return jnp.std(solve(s))
        exc = geometry_excitations(train, keys, ProfileErrorSpec(grade=grade), **vals)
        return jnp.mean(jax.vmap(lambda e: jnp.std(solve(s, (e,))))(exc))

    rows = []
    us = np.linspace(-half_width, half_width, points)
    for name in params:
        f = jax.jit(lambda u, n=name: rms(n, u))
        if modal is None:
            ad = float(jax.jit(lambda u, n=name: jax.jvp(lambda x: rms(n, x), (u,), (1.0,))[1])(0.0))
        else:
            ad = float(jax.jit(jax.grad(lambda u, n=name: rms(n, u)))(0.0))
        fd = {f"fd_{h:g}": _richardson(lambda d: float(f(d)), h) for h in fd_steps}
        tiny = np.array([float(f(k * 1e-10)) for k in range(5)])
        row = {"config": config, "solver": solver + (" (modes frozen)" if freeze else ""), "channel": channel,
               "grade": grade, "param": name, "rms": float(f(0.0)), "noise": float(np.ptp(tiny) / abs(tiny[0])), "ad": ad,
               **fd, **{f"|ad-fd_{h:g}|/|ad|": abs(ad - fd[f"fd_{h:g}"]) / abs(ad) for h in fd_steps}}
        if points > 0:
            vals = np.array([float(f(u)) for u in us])
            c2, c1, c0 = np.polyfit(us, vals, 2)
            resid = vals - np.polyval([c2, c1, c0], us)
            row.update({"slope": float(c1), "ad/slope": ad / float(c1),
                        "rough": float(np.sqrt(np.mean(resid ** 2)) / (abs(c1) * half_width))})
        rows.append(row)
    return rows


def main(argv=None) -> int:
    from gearjax.dynamics.traced_geometry import GEOMETRY_PARAMS

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params", default="module_mm,helix_angle_deg,face_width_mm,pressure_angle_deg")
    ap.add_argument("--half-width", type=float, default=2e-3)
    ap.add_argument("--points", type=int, default=9, help="sweep points (0: no sweep)")
    ap.add_argument("--channel", default="vertical", help="the channel whose RMS is differentiated")
    ap.add_argument("--fd-steps", default="1e-4", help="relative FD steps (comma separated)")
    ap.add_argument("--configs", default="default,refined")
    ap.add_argument("--grade", type=int, default=None, help="2 draws of this DIN 3962 grade (default: ideal gears)")
    ap.add_argument("--solver", default="simulator", choices=("simulator", "modal"))
    ap.add_argument("--freeze-modes", action="store_true", help="simulator: the nominal geometry's propagators")
    ap.add_argument("--load-nm", type=float, default=10.0, help="brake torque [N m] (default 10)")
    a = ap.parse_args(argv)
    params = a.params.split(",")
    for p in params:
        if p not in GEOMETRY_PARAMS:
            ap.error(f"--params: {p!r} is not one of {', '.join(GEOMETRY_PARAMS)}")
    configs = a.configs.split(",")
    for c in configs:
        if c not in CONFIGS:
            ap.error(f"--configs: {c!r} is not one of {', '.join(CONFIGS)}")
    from _bench import report

    if a.grade is not None:
        from gearjax.mesh.deviations import ProfileErrorSpec

        try:
            ProfileErrorSpec(grade=a.grade)
        except ValueError as e:
            ap.error(f"--grade: {e}")
    steps = tuple(float(h) for h in a.fd_steps.split(","))
    if a.freeze_modes and a.solver != "simulator":
        ap.error("--freeze-modes: only with --solver simulator")
    moved = [p for p in params if p in ("module_mm", "helix_angle_deg", "face_width_mm")]
    if a.freeze_modes and moved:
        ap.error(f"--freeze-modes: {moved[0]} changes the wheels' masses, which frozen modes would contradict "
                 f"(valid: pressure_angle_deg, tip_relief_length_mm, tip_relief_depth_um)")
    rows = [r for c in configs for r in sweep(c, params, a.half_width, a.points, a.grade, a.channel, steps, a.solver,
                                              a.freeze_modes, a.load_nm)]
    report("geometry_gradients", rows, {"half_width": a.half_width, "points": a.points, "channel": a.channel,
                                        "solver": a.solver, "freeze_modes": a.freeze_modes, "load_nm": a.load_nm,
                                        "configs": {c: CONFIGS[c] for c in configs}})
    return 0


if __name__ == "__main__":
    sys.exit(main())
