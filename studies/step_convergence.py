"""RMS of the `Simulator`'s signals against its step (docs/calibration.md, "Gradients"):
khk with tip relief, 40 rps, 10 N m, phase "nominal", 0.01 s at 40 kHz after 0.01 s, ideal
gears and one DIN 7 draw (seed 0), max_step_us 10 (the default), 5, 2 and 1. Run on two
commits to compare their discretisations (e.g. before and after a change of coordinates).

    python studies/step_convergence.py [--channels mesh_force_0,vertical] [--steps-us 10,5,2,1]

Run time: ~1.5 min on 2 CPU cores.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--channels", default="mesh_force_0,vertical")
    ap.add_argument("--steps-us", default="10,5,2,1")
    a = ap.parse_args(argv)
    try:
        steps = [float(s) for s in a.steps_us.split(",")]
    except ValueError:
        ap.error(f"--steps-us: {a.steps_us!r} is not a comma-separated list of numbers")
    if not steps or min(steps) <= 0:
        ap.error(f"--steps-us: every step must be > 0 us, got {a.steps_us!r}")
    import gearjax
    from gearjax import Simulator, get_train
    from gearjax.mesh.deviations import ProfileErrorSpec

    train = get_train("khk", tip_relief=True)
    print(f"gearjax at {gearjax.__file__}")
    print(f"{'channel':14s} {'step_us':>8s} {'rms_ideal':>12s} {'rms_din7':>12s}")
    for ch in a.channels.split(","):
        for st in steps:
            sim = Simulator(train, fs_hz=40_000.0, duration_s=0.01, settle_s=0.01, channels=(ch,), phase="nominal",
                            max_step_us=st)
            ideal = np.std(np.asarray(sim.run(40.0, 10.0))[0])
            din7 = np.std(sim.simulate(40.0, 10.0, spec=ProfileErrorSpec(grade=7), seed=0, draws=1).channels[ch][0])
            print(f"{ch:14s} {st:8g} {ideal:12.7g} {din7:12.7g}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
