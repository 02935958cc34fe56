"""Benchmark: the pieces of a damping-profiled calibration on the PHM09 problem of
`studies/calibrate_phm09.py` (its default settings, geometry of the shipped fit).

Rows: the basis solves (`CalibrationProblem.gram`: 2 + draws x terms solves per speed), their
VJP (`gram_vjp`), one loss evaluation and one loss value-and-gradient at fixed statistics
(what the inner fits repeat), and one inner fit (100 L-BFGS steps, no solves; what the
geometry scan runs per start and grid point). Compile (first call) reported apart from
the steady state (median of the repeats).

Usage: python benchmarks/bench_calibration.py [--repeats 5]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))     # calibrate_phm09

import _bench  # noqa: E402
import calibrate_phm09 as C  # noqa: E402
import gearjax  # noqa: E402,F401  (float64)
from gearjax.calibrate.loss import objective_value_and_grad  # noqa: E402
from gearjax.calibrate.optimise import inner_fit  # noqa: E402
from gearjax.calibrate.problem import CalibrationProblem  # noqa: E402
from gearjax.data.phm09 import measured_table  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args(argv)
    cfg = C.config(C.parse_args([]))
    prob = CalibrationProblem(measured_table(), cfg).with_geometry({"module_mm": 2.0, "helix_angle_deg": 25.0})
    u = jnp.asarray(prob.u0)
    others = tuple(i for i in range(len(prob.names)) if i not in prob.params.index("damping"))
    rows = []

    def row(name, fn, *args, repeats=a.repeats):
        first, steady, out = _bench.timed(fn, *args, repeats=repeats)
        rows.append({"step": name, "first_s": first, "steady_s": steady})
        return out

    st = row("basis solves (gram)", prob.gram, u)
    val, (gu, gst) = row("loss value_and_grad at fixed statistics", objective_value_and_grad, prob.objective, u, st,
                         repeats=50)
    row("basis VJP (gram_vjp)", prob.gram_vjp, u, gst)
    loss = eqx.filter_jit(lambda objective, u_, st_: objective.loss(u_, st_))
    row("loss at fixed statistics", loss, prob.objective, u, st, repeats=50)
    row("inner fit (100 L-BFGS steps)", inner_fit, prob.objective, u, st, others)
    _bench.report("calibration", rows, {"problem": {"speeds": list(prob.targets.speeds), "draws": cfg.draws,
                                                    "solves": prob.basis.solves, "bins": len(getattr(st, "bins", st.freq_hz)),
                                                    "frequency_bins": int(st.freq_hz.shape[0]),
                                                    "free": len(prob.names)}})


if __name__ == "__main__":
    main()
