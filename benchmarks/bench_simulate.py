"""Benchmark: one draw of 1 s at 50 kHz output (after the default settling time) for
bgu_spur_17_38 and khk, and batched draws; compile time separate from steady state.
The group's MATLAB/Octave model takes 68-76 s per 1.9 s simulated on this machine
(shared/reference/bgu-spur/*summary.txt, s17_38_din7_seeds.csv). Prints JSON + table.

    python benchmarks/bench_simulate.py [--duration 1.0] [--fs 50000] [--batch 32]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import gearjax  # noqa: E402,F401
from _bench import report, timed  # noqa: E402
from gearjax.mesh.deviations import ProfileErrorSpec  # noqa: E402
from gearjax.dynamics.simulate import Simulator  # noqa: E402
from gearjax.presets import get_train  # noqa: E402

REF_S_PER_SIM_S = 72.0 / 1.9     # the group's model: ~68-76 s per 1.9 s simulated (Octave)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--fs", type=float, default=50_000.0)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--presets", default="bgu_spur_17_38,khk")
    a = ap.parse_args(argv)
    rows = []
    for preset in a.presets.split(","):
        sim = Simulator(get_train(preset), fs_hz=a.fs, duration_s=a.duration)
        simulated = sim.settle_s + a.duration
        c1, s1, _ = timed(lambda: sim.run(40.0, 10.0), repeats=2)
        keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(0), i))(jnp.arange(a.batch))
        exc = sim.draw_excitations(keys, ProfileErrorSpec(grade=7))
        sp, ld = jnp.full(a.batch, 40.0), jnp.full(a.batch, 10.0)
        cb, sb, _ = timed(lambda: sim.run_batch(sp, ld, exc), repeats=1)
        rows.append({"preset": preset, "fs_hz": a.fs, "kept_s": a.duration, "simulated_s": simulated,
                     "steps_per_sample": sim.steps, "one_compile_s": c1 - s1, "one_draw_s": s1,
                     "s_per_simulated_s": s1 / simulated,
                     "speedup_vs_reference": REF_S_PER_SIM_S / (s1 / simulated),
                     "batch": a.batch, "batch_compile_s": cb - sb, "batch_s": sb,
                     "batch_s_per_draw_simulated_s": sb / (a.batch * simulated)})
    report("simulate", rows, {"reference_s_per_simulated_s": REF_S_PER_SIM_S})


if __name__ == "__main__":
    main()
