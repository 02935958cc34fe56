"""Compile cost of the suite's largest program, under XLA's default CPU flags and under the
test processes' flags (tests/conftest.py `_FAST_XLA`), each in a fresh process.

The program: d RMS / d (zeta, error scale) by reverse mode through the `ModalSolver` (the
one of tests/test_modal.py::test_gradients_match_finite_differences: bgu_spur_17_38,
40 kHz, 6 ms after 4 ms, 2 DIN 7 draws). Reported per flag set: the StableHLO size (lines,
while loops), trace + lowering CPU-s, backend compile CPU-s, one run's CPU-s and the
gradient (the same under every flag set, to round-off). `--passes` also sums XLA's HLO pass
times (from its `hlo_pass_pipeline` log) of the compile.

    python benchmarks/bench_compile.py [--passes] [--json out.json]

Prints JSON and a table (docs/testing.md quotes it).
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import re
import subprocess
import sys
import time

FLAG_SETS = {
    "xla-default": "",
    "tests": "--xla_cpu_use_fusion_emitters=false --xla_backend_optimization_level=1 "
             "--xla_llvm_disable_expensive_passes=true",
}


def _child() -> None:
    import jax
    import jax.numpy as jnp
    import numpy as np

    import gearjax  # noqa: F401
    from gearjax import ModalSolver, ProfileErrorSpec, Simulator, draw_keys, get_train

    sim = Simulator(get_train("bgu_spur_17_38"), fs_hz=40_000.0, duration_s=0.006, settle_s=0.004,
                    channels=("vertical",), phase="nominal")
    exc = sim.draw_excitations(draw_keys(3, np.arange(2)), ProfileErrorSpec(grade=7))
    solver = ModalSolver(sim)
    rig = sim.train.rig
    sp, ld = jnp.full(2, 40.0), jnp.full(2, 10.0)

    def rms(zeta, scale):
        e = tuple(x.scaled(scale) for x in exc)
        y = solver.with_damping(zeta, rig)(sp, ld, e, exc_events=(True,))[:, 0]
        return jnp.mean(jnp.std(y, axis=-1))

    vg = jax.jit(jax.value_and_grad(rms, argnums=(0, 1)))
    t0 = time.process_time()
    low = vg.lower(0.05, 1.0)
    t1 = time.process_time()
    text = low.as_text()
    comp = low.compile()
    t2 = time.process_time()
    val, (gz, gs) = comp(0.05, 1.0)
    jax.block_until_ready(gs)
    t3 = time.process_time()
    print(json.dumps({"hlo_lines": text.count("\n"), "while_loops": text.count("stablehlo.while"),
                      "trace_lower_cpu_s": round(t1 - t0, 2), "compile_cpu_s": round(t2 - t1, 2),
                      "run_cpu_s": round(t3 - t2, 3), "rms_g": float(val), "d_rms_d_zeta": float(gz),
                      "d_rms_d_scale": float(gs)}))


def _passes(log: str) -> dict:
    unit = {"us": 1e-6, "ms": 1e-3, "s": 1.0, "min": 60.0}
    tot = collections.Counter()
    for line in log.splitlines():
        m = re.search(r"HLO pass: (\S+) time: ([\d.]+) (us|ms|s|min) ", line)
        if m:
            tot[m.group(1)] += float(m.group(2)) * unit[m.group(3)]
    return {"hlo_passes_s": round(sum(tot.values()), 1), "top": {k: round(v, 2) for k, v in tot.most_common(6)}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--passes", action="store_true", help="also sum XLA's HLO pass times (verbose log)")
    ap.add_argument("--json", default=None, help="write the results here too")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        return _child()
    out = {}
    for name, flags in FLAG_SETS.items():
        env = dict(os.environ, XLA_FLAGS=flags, EQX_ON_ERROR="nan")
        env.pop("JAX_COMPILATION_CACHE_DIR", None)
        if a.passes:
            env.update(TF_CPP_MIN_LOG_LEVEL="0", TF_CPP_VMODULE="hlo_pass_pipeline=1")
        r = subprocess.run([sys.executable, __file__, "--child"], env=env, capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(f"{name}: child failed\n{r.stderr[-2000:]}")
        out[name] = json.loads(r.stdout.strip().splitlines()[-1])
        if a.passes:
            out[name].update(_passes(r.stderr))
    print(json.dumps(out, indent=1))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)
    cols = ("hlo_lines", "while_loops", "trace_lower_cpu_s", "compile_cpu_s", "run_cpu_s", "d_rms_d_zeta")
    print("\n" + f"{'flags':12s} " + " ".join(f"{c:>18s}" for c in cols))
    for name, r in out.items():
        print(f"{name:12s} " + " ".join(f"{r[c]:>18.6g}" for c in cols))


if __name__ == "__main__":
    main()
