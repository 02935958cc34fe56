#!/usr/bin/env python
"""Measured vs simulated PHM09 mesh-order amplitudes (issue 17; docs/calibration.md,
"PHM09 spectrum: orders").

Measured: `amp_o8` and `amp_o16` of gearjax/data/phm09_measured.csv (input-shaft orders 8
and 16 = output orders 40 and 80; rectangular window over the whole tach-resampled record,
g 0-peak), mean over the repeats. Simulated: the calibrated model of
gearjax/data/phm09_fit.json (`calibrated_model`, its damping, damping frame, error scale,
torques and gains), simulated at 160 kHz, decimated (anti-aliased, `signals.decimate`) to
20 kHz with the filter's edges dropped, 15 input revolutions (the train's period with
profile errors, so every line is on a bin), resampled at the nominal speed, rectangular
window; amplitudes power-averaged over the fit's draws (2, seed 0).

    python studies/phm09_mesh_orders.py [--draws N] [--speeds 30,40,50]

Run time: ~3 min on 2 CPU cores.
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

import gearjax
from gearjax import signals as S
from gearjax.calibrate import calibrated_model

DATA = Path(gearjax.__file__).parent / "data"
FS, Q, TRIM, SPR, REVS = 20_000.0, 8, 40, 256, 15
ORDERS = {40: 8, 80: 16}            # output order -> input order


def simulated(fit: dict, speed: float, label: str, draws: int) -> dict:
    dur = REVS / speed + (2 * TRIM + 2) / FS
    model = calibrated_model({**fit, "fs_hz": Q * FS, "duration_s": dur, "oversample": 1})   # decimated here
    r = model.simulate(speed, load_label=label, draws=draws, seed=0)
    out = {}
    for ch, y in r.channels.items():
        amps = []
        for d in range(y.shape[0]):
            x = S.decimate(y[d], Q)[TRIM:-TRIM]
            ra = S.angular_resample(x, FS, speed_rps=speed, samples_per_rev=SPR)
            assert ra.n_rev == REVS
            o, a = S.order_spectrum(ra.x, SPR)
            amps.append([a[int(np.argmin(np.abs(o - k)))] for k in ORDERS.values()])
        out[ch] = np.sqrt(np.mean(np.square(amps), axis=0))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=2)
    ap.add_argument("--speeds", default="30,40,50")
    args = ap.parse_args(argv)
    t0 = time.time()
    fit = json.loads((DATA / "phm09_fit.json").read_text())
    meas = pd.read_csv(DATA / "phm09_measured.csv", comment="#")
    rows = []
    for speed in (float(s) for s in args.speeds.split(",")):
        for label in ("High", "Low"):
            sim = simulated(fit, speed, label, args.draws)
            for ch in ("input", "output"):
                m = meas[(meas.nominal_speed_hz == speed) & (meas.load_label == label) & (meas.channel == ch)]
                for i, (oo, io) in enumerate(ORDERS.items()):
                    mv = float(m[f"amp_o{io}"].mean())
                    sv = float(sim[ch][i])
                    rows.append({"speed_hz": speed, "label": label, "channel": ch, "output_order": oo,
                                 "measured_g": mv, "simulated_g": sv, "measured_over_simulated": mv / sv,
                                 "log10_gap": math.log10(mv / sv)})
    df = pd.DataFrame(rows)
    with pd.option_context("display.width", 140, "display.float_format", "{:.3g}".format):
        print(df.to_string(index=False))
    print(f"median measured/simulated: order 40 {df[df.output_order == 40].measured_over_simulated.median():.3g}, "
          f"order 80 {df[df.output_order == 80].measured_over_simulated.median():.3g}")
    print(f"wall {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
