"""Why the PHM09 fit cannot reach the stage-2 mesh lines (issue 17; docs/calibration.md,
"What limits it").

Unit-load basis responses of the calibration (phase "nominal", elastic damping, fs 40 kHz
x oversample 2, 0.1 s after 0.04 s, 2 DIN 7 draws, seed 0), scaled to 100 N m at the output:
1. the order-8 (stage-2 mesh) and order-16 (stage-1 mesh) amplitudes of the two sensor
   channels over helix angle x stage-2 face width (module 2 mm, damping 0.05);
2. the same orders of each wheel's y acceleration at the shipped fit's geometry and damping.
Measured (phm09_measured.csv, amp_o8): 0.03-0.41 g.

    python studies/phm09_stage2_orders.py          (~3 min on 2 CPU cores)
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

import gearjax
from gearjax.calibrate import CalibrationConfig, CalibrationProblem
from gearjax.calibrate.problem import common_template
from gearjax.calibrate.scan import geometry_grid
from gearjax.data.phm09 import measured_table

FIT = Path(gearjax.__file__).parent / "data" / "phm09_fit.json"
WHEELS = ("y_input_pinion", "y_intermediate_gear", "y_intermediate_pinion", "y_output_gear")
LOAD_NM = 100.0


def _problem(df, channels, **kw):
    cfg = CalibrationConfig(preset="phm09_helical", free=("damping", "error_scale", "gain", "torque", "noise"),
                            channels=channels, fs_hz=40_000.0, duration_s=0.1, settle_s=0.04, oversample=2, draws=2,
                            torques={"Low": LOAD_NM, "High": 15.0}, hold_torques=("Low",), orders=(8.0, 16.0),
                            progress=False, **kw)
    return CalibrationProblem(df, cfg)


def _unit_load_amplitudes(prob, u):
    """(S, C, 2) amplitudes [g] at orders 8 and 16 of the load basis response at LOAD_NM
    (draws power-averaged)."""
    P = prob.gram(u).projections()
    A = np.abs(np.asarray(P))[:, :, :, 1, :] * LOAD_NM               # (S, D, C, O)
    return np.sqrt((A ** 2).mean(axis=1))


def main():
    df = measured_table()
    print("1. sensor channels, module 2 mm, damping 0.05, 100 N m: order 8 / order 16 [g] at 30, 40, 50 Hz")
    prob = _problem(df, ("input", "output"))
    grid = geometry_grid(**{"helix_angle_deg": (10.0, 20.0, 30.0), "face_width_mm@1": (10.0, 20.0, 30.0, 40.0)})
    sims = [prob.simulator_for(g) for g in grid]
    template = common_template(prob.basis.sim, sims)
    o8 = []
    for g, sim in zip(grid, sims):
        p = prob.with_geometry(g, template, sim)
        a = _unit_load_amplitudes(p, p.u0)
        o8.append(a[..., 0])
        print(f"  {g}: input {np.round(a[:, 0, 0], 4).tolist()} / {np.round(a[:, 0, 1], 4).tolist()}, "
              f"output {np.round(a[:, 1, 0], 4).tolist()} / {np.round(a[:, 1, 1], 4).tolist()}")
    print(f"  order 8 over the grid: {np.min(o8):.1e} - {np.max(o8):.1e} g")
    fit = json.loads(FIT.read_text())
    sensor = df[df.channel == "input"]                  # the table's points, one row set per wheel channel
    wheels = pd.concat([sensor.assign(channel=w) for w in WHEELS])
    z = float(np.atleast_1d(fit["damping"])[0])
    prob = _problem(wheels, WHEELS, geometry=fit["geometry"], start={"damping": z},
                    bounds={"damping": (z / 2, min(2 * z, 0.99))})
    a = _unit_load_amplitudes(prob, prob.u0)
    print(f"2. each wheel's y acceleration, the fit's geometry {fit['geometry']}, damping {z:.3g}, 100 N m:")
    for i, s in enumerate(prob.targets.speeds):
        print(f"  {s:g} Hz: order 8 " + ", ".join(f"{w[2:]} {a[i, c, 0]:.4f}" for c, w in enumerate(WHEELS))
              + " g; order 16 " + ", ".join(f"{w[2:]} {a[i, c, 1]:.4f}" for c, w in enumerate(WHEELS)) + " g")


if __name__ == "__main__":
    main()
