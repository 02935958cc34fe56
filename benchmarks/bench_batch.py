"""Benchmark: batched throughput in kept draw-seconds per wall second (B draws x the kept
duration, over the wall time of one batched call; the settling lead is part of the cost),
compile time reported separately (first call minus steady state), all in one run:

- "modal": `gearjax.dynamics.modal.ModalSolver.run_batch` (float64, and float32);
- "previous": `Simulator.run_batch` (dense ETDRK4 at the default 10 us step);
- "rk4": a plain batched RK4 in JAX written here: the same assembled system with dense
  n x n matrices (M^-1 K0, M^-1 C), the mesh as k_m(tau) (h0 h0^T + E[z^2] h1 h1^T) plus
  the profile force from a hunting-period table (one gather each per stage, nominal
  phase), lax.scan over fixed steps no longer than the explicit-stability limit
  2.5 / w_max of the preset's highest mode (about 1.4 us for khk, whose tilt modes are at
  273 kHz), accelerations out at every sample;
- "rk4_spur_6.25us": the issue's reference baseline, the same RK4 on bgu_spur_17_38
  (ideal profile, highest mode 69.6 kHz) at 6.25 us steps.
Profile-error draws (DIN grade --grade) are made once, outside the timings (their cost is
reported as draw_s).

    python benchmarks/bench_batch.py [--preset khk --grade 7 --batch 256 --duration 1 --fs 50000]
                                  [--processes 2] [--prev-batch 64] [--skip previous,rk4] [--json]

--processes N (N > 1) adds rows for the modal solver and the spur RK4 baseline run in N
processes at once, each pinned to one core with XLA's intra-op threads off, each on its
own B / N draws (the same draws as the single-process rows): the wall time of a call is from
releasing all N together to the last one done, compile excluded (each process compiles and
runs once first). This is how the dataset runner uses cores (`--workers N`: one process each).
(pmap over two host devices hung with both cores idle on this machine, with or without
equinox's runtime checks, EQX_ON_ERROR=nan.)
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

# a child of --processes: one core, XLA's intra-op threads off (set before JAX starts)
_CHILD = os.environ.get("GEARJAX_BENCH_CHILD")
if _CHILD:
    from _pin import pin_to_core

    pin_to_core(int(_CHILD.split(":")[1]))

import equinox as eqx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import gearjax  # noqa: E402,F401
from _bench import block, close_children, machine, release  # noqa: E402
from gearjax.dynamics.modal import ModalSolver, excitation_has_jumps as _has_jumps  # noqa: E402
from gearjax.dynamics.ode import PeriodicForce  # noqa: E402
from gearjax.dynamics.simulate import Simulator  # noqa: E402
from gearjax.mesh.deviations import ProfileErrorSpec  # noqa: E402
from gearjax.presets import get_train  # noqa: E402
from gearjax.random import draw_keys  # noqa: E402

SPEED, LOAD = 40.0, 10.0


def timed(fn, repeats):
    t0 = time.perf_counter()
    block(fn())
    first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        block(fn())
        runs.append(time.perf_counter() - t0)
    return first, float(np.median(runs))


# ---------------------------------------------------------------- plain RK4 baseline

def rk4_runner(sim: Simulator, table, h_max: float):
    """A plain batched RK4 of the simulator's system (nominal phase, dense matrices)."""
    s = sim.system
    n = s.n
    steps = max(1, int(math.ceil(1.0 / (sim.fs_hz * h_max) - 1e-9)))
    h = 1.0 / (sim.fs_hz * steps)
    Mi = 1.0 / s.mass
    K0 = Mi[:, None] * s.K0
    C = Mi[:, None] * s.C
    meshes = [(Mi * m.h0, m.h0, Mi * m.h1, m.h1, m.ez2, m.gms, float(m.speed_ratio * m.teeth_driver))
              for m in s.meshes]
    r = s.speed_ratio
    motor = np.zeros(n)
    motor[s.motor_dof] = float(s.motor_k) * float(Mi[s.motor_dof])
    brake = np.zeros(n)
    brake[s.brake_dof] = -float(np.sign(r[s.brake_dof])) * float(Mi[s.brake_dof])
    Cv = (s.C @ r) * Mi if s.damping_frame == "elastic" else np.zeros(n)
    rows = sim.rows                                    # (n_ch, n) accelerations -> channels
    n_total = (sim.n_lead + sim.n_out) * steps

    @jax.jit
    def run(speed, load, tabs):
        B = speed.shape[0]
        w = 2 * jnp.pi * speed

        def acc(t, x, v):
            a = -(K0 @ x) - C @ v + (motor[:, None] * (w * t)[None] + Cv[:, None] * w[None]
                                    + brake[:, None] * load[None])
            for j, (mh0, h0, mh1, h1, ez2, gms, zr) in enumerate(meshes):
                tau = speed * zr * t
                k = jnp.interp(jnp.mod(tau, 1.0) * gms.shape[0], jnp.arange(gms.shape[0] + 1),
                               jnp.concatenate([gms, gms[:1]]))
                e = 0.0 if tabs[j] is None else jax.vmap(lambda tb, tt: tb.force(tt))(tabs[j], tau)
                a = a - mh0[:, None] * (k * (h0 @ x) + e)[None] - mh1[:, None] * (k * ez2 * (h1 @ x))[None]
            return a

        def step(carry, i):
            x, v = carry
            t = i * h
            k1x, k1v = v, acc(t, x, v)
            k2x, k2v = v + 0.5 * h * k1v, acc(t + 0.5 * h, x + 0.5 * h * k1x, v + 0.5 * h * k1v)
            k3x, k3v = v + 0.5 * h * k2v, acc(t + 0.5 * h, x + 0.5 * h * k2x, v + 0.5 * h * k2v)
            k4x, k4v = v + h * k3v, acc(t + h, x + h * k3x, v + h * k3v)
            x1 = x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
            v1 = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            return (x1, v1), None

        def sample(carry, k):
            carry, _ = jax.lax.scan(step, carry, k * steps + jnp.arange(steps))
            x, v = carry
            return carry, rows @ acc((k + 1) * steps * h, x, v)

        x0 = jnp.zeros((n, B))
        v0 = jnp.asarray(r)[:, None] * w[None]
        _, out = jax.lax.scan(sample, (x0, v0), jnp.arange(sim.n_lead + sim.n_out - 1))
        return out[sim.n_lead - 1:]

    return run, steps, h, n_total


def make_modal(a, sim, exc, B, dtype, modal_opts):
    """A zero-argument call of the modal solver on B draws exc (None: ideal profiles), and
    its row fields."""
    solver = ModalSolver(sim, dtype=dtype, **modal_opts)
    sp, ld = jnp.full(B, SPEED), jnp.full(B, LOAD)
    solver.check_inputs(sp, ld, exc)
    points = solver.table_points(exc)
    ev = tuple(_has_jumps(e) for e in exc) if exc is not None else None
    # the hunting-period tables are built inside the timed call (part of the cost): the
    # solver's "auto" table choice is made here on the host (`table_points`) and fixed as its
    # `excitation_table`, so that the traced call does not look at the (traced) draws
    if exc is not None and solver.excitation_table == "auto" and len(set(points)) == 1:
        solver = ModalSolver(sim, dtype=dtype, **{**modal_opts, "excitation_table": points[0]})
    elif exc is not None and len(set(points)) > 1:      # per-mesh choices: tables built untimed
        exc = solver.resolve_tables(exc)
    # the solver is an argument, as in `ModalSolver.run_batch`: closed over, its arrays become
    # constants of the program, and the spur preset at 20 kHz ran 5x slower so (16 draws x
    # 0.2 s: 16.1 s against run_batch's 3.0 s)
    g = eqx.filter_jit(lambda s_, sp_, ld_, e_: s_(sp_, ld_, e_, exc_events=ev))
    return (lambda: g(solver, sp, ld, exc)), dict(dtype=dtype, steps_per_sample=solver.st.S, n_sub=solver.st.M,
                                                   block=solver.st.K)


RK4_CASES = {"rk4": None, "rk4_spur_6.25us": ("bgu_spur_17_38", 0, 6.25e-6)}


def make_rk4(a, sim, exc, B, name):
    """A zero-argument call of the plain RK4 baseline `name` on B draws exc (None: ideal)."""
    preset, grade, h_max = (a.preset, a.grade, None) if RK4_CASES[name] is None else RK4_CASES[name]
    rsim = sim if preset == a.preset else Simulator(get_train(preset), fs_hz=a.fs, duration_s=a.duration)
    w_max = float(np.max(np.asarray(rsim.system.modal_omega)))
    h_lim = 2.5 / w_max if h_max is None else h_max
    if grade:
        e_r = tuple(jax.vmap(lambda e: PeriodicForce.from_excitation(e, 256))(x) for x in exc)
    else:
        e_r = (None,) * len(rsim.system.meshes)
    run, steps, h, _ = rk4_runner(rsim, e_r, h_lim)
    sp, ld = jnp.full(B, SPEED), jnp.full(B, LOAD)
    return (lambda: run(sp, ld, e_r)), dict(dtype="float64", steps_per_sample=steps, step_us=round(h * 1e6, 3),
                                            rk4_preset=preset)


def _draws(sim, a, lo, hi):
    spec = ProfileErrorSpec(grade=a.grade) if a.grade else ProfileErrorSpec.ideal()
    return sim.draw_excitations(draw_keys(0, np.arange(lo, hi)), spec)


def _make(a, sim, exc, B, kind, modal_opts):
    if kind.startswith("modal_"):
        return make_modal(a, sim, exc, B, kind[len("modal_"):], modal_opts)
    return make_rk4(a, sim, exc, B, kind)


def child_main(a, modal_opts):
    """A --processes child: build its call on draws [i B/N, (i+1) B/N), run it once (compile),
    print 'ready <first s> <row fields as JSON>', then one timed call per 'go' line on stdin
    ('done <s>')."""
    kind, i, n = _CHILD.split(":")[0], int(_CHILD.split(":")[1]), int(_CHILD.split(":")[2])
    b = a.batch // n
    sim = Simulator(get_train(a.preset), fs_hz=a.fs, duration_s=a.duration)
    exc = _draws(sim, a, i * b, (i + 1) * b)
    block(exc)
    fn, fields = _make(a, sim, exc, b, kind, modal_opts)
    t0 = time.perf_counter()
    block(fn())
    print(f"ready {time.perf_counter() - t0:.6f} {json.dumps(fields, separators=(',', ':'))}", flush=True)
    for line in sys.stdin:
        if line.strip() != "go":
            break
        t0 = time.perf_counter()
        block(fn())
        print(f"done {time.perf_counter() - t0:.6f}", flush=True)


def in_processes(kind, n, repeats, argv):
    """(first-call seconds, median wall seconds of n concurrent calls, the row fields) of
    `kind` in n child processes (module doc)."""
    procs = [subprocess.Popen([sys.executable, __file__, *argv], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True, env={**os.environ, "GEARJAX_BENCH_CHILD": f"{kind}:{i}:{n}"})
             for i in range(n)]
    try:
        def wait(tag):
            lines = []
            for p in procs:
                line = p.stdout.readline().split(maxsplit=2)
                if not line or line[0] != tag:
                    raise RuntimeError(f"bench_batch child ({kind}) failed (exit {p.poll()})")
                lines.append(line)
            return lines
        ready = wait("ready")
        first = max(float(r[1]) for r in ready)
        fields = json.loads(ready[0][2])
        walls = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            release(procs)
            wait("done")
            walls.append(time.perf_counter() - t0)
    finally:
        close_children(procs)
    steady = float(np.median(walls))
    return first + steady, steady, fields


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="khk")
    ap.add_argument("--grade", type=int, default=7)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--fs", type=float, default=50_000.0)
    ap.add_argument("--processes", type=int, default=1,
                    help="also run the modal solver and the spur RK4 in this many one-core processes")
    ap.add_argument("--prev-batch", type=int, default=64, help="batch of the previous solver")
    ap.add_argument("--rk4-batch", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--skip", default="", help="comma list of: previous, rk4, float32, single (the one-process rows)")
    ap.add_argument("--modal", default="", help="ModalSolver options, e.g. block=32,steps_per_sample=2")
    ap.add_argument("--json", action="store_true", help="print only the JSON document")
    a = ap.parse_args(argv)
    modal_opts = {k: (int(v) if v.lstrip("-").isdigit() else v) for k, v in
                  (kv.split("=", 1) for kv in a.modal.split(",") if kv)}
    if _CHILD:
        return child_main(a, modal_opts)
    if a.processes < 1 or a.batch % a.processes:
        raise SystemExit(f"--processes {a.processes}: must be >= 1 and divide --batch {a.batch}")
    skip = set(filter(None, a.skip.split(",")))
    train = get_train(a.preset)
    sim = Simulator(train, fs_hz=a.fs, duration_s=a.duration)
    rows = []
    t0 = time.perf_counter()
    exc = _draws(sim, a, 0, a.batch)
    block(exc)
    draw_s = time.perf_counter() - t0
    common = {"preset": a.preset, "grade": a.grade, "fs_hz": a.fs, "kept_s": a.duration,
              "settle_s": sim.settle_s}

    def row(name, batch, first, steady, **kw):
        rows.append({"solver": name, "batch": batch, "processes": kw.pop("processes", 1), **common,
                     "compile_s": round(first - steady, 2), "steady_s": round(steady, 3),
                     "kept_draw_s_per_s": round(batch * a.duration / steady, 2), **kw})

    dtypes = ("float64",) + (() if "float32" in skip else ("float32",))
    rk4s = () if "rk4" in skip else tuple(RK4_CASES)
    if "single" not in skip:
        for dtype in dtypes:
            fn, kw = make_modal(a, sim, exc, a.batch, dtype, modal_opts)
            first, steady = timed(fn, a.repeats)
            row("modal", a.batch, first, steady, **kw)
        if "previous" not in skip:
            nb = min(a.prev_batch, a.batch)
            e_prev = jax.tree_util.tree_map(lambda v: v[:nb], exc)
            f = jax.jit(jax.vmap(lambda s_, l_, e_: sim(s_, l_, e_)))
            sp, ld = jnp.full(nb, SPEED), jnp.full(nb, LOAD)
            first, steady = timed(lambda: f(sp, ld, e_prev), 1)
            row("previous", nb, first, steady, dtype="float64", steps_per_sample=sim.steps)
        for name in rk4s:
            nb = min(a.rk4_batch, a.batch)
            fn, kw = make_rk4(a, sim, jax.tree_util.tree_map(lambda v: v[:nb], exc), nb, name)
            first, steady = timed(fn, 1)
            row(name, nb, first, steady, **kw)
    if a.processes > 1:
        for kind in tuple(f"modal_{d}" for d in dtypes) + tuple(k for k in rk4s if k != "rk4"):
            first, steady, fields = in_processes(kind, a.processes, a.repeats if kind.startswith("modal") else 1,
                                                 argv)
            row(kind.split("_float")[0] if kind.startswith("modal_") else kind, a.batch, first, steady,
                processes=a.processes, **fields)
    best = {}
    for r in rows:
        key = r["solver"] + ("" if r["dtype"] == "float64" else "_f32") + ("" if r["processes"] == 1 else
                                                                              f"_x{r['processes']}")
        best[key] = r["kept_draw_s_per_s"]
    ratios = {}
    for top in ("modal", f"modal_x{a.processes}"):        # one process against one-process rows only
        if top in best:
            ratios.update({f"{top}_over_{k}": round(best[top] / v, 2) for k, v in best.items()
                           if not k.startswith("modal") and (top != "modal" or "_x" not in k)})
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    doc = {"benchmark": "bench_batch", "machine": machine(), "loadavg": load, "draw_s": round(draw_s, 2),
           "speed_rps": SPEED, "load_nm": LOAD, "rows": rows, "ratios": ratios}
    print(json.dumps(doc, indent=2))
    if not a.json:
        keys = ["solver", "dtype", "batch", "processes", "steps_per_sample", "compile_s", "steady_s",
                "kept_draw_s_per_s"]
        print()
        print("  ".join(f"{k:>17s}" for k in keys))
        for r in rows:
            print("  ".join(f"{str(r.get(k, '')):>17s}" for k in keys))
        print("ratios:", ratios, " load average:", load)


if __name__ == "__main__":
    main()
