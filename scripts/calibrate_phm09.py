"""Calibrate `phm09_helical` to the measured PHM09 helical-1 RMS table (issue 7).

Measured: gearjax/data/phm09_measured.csv (rms_g: mean-removed, full band 0-33 kHz of
the 66.7 kHz records; the band 0-20 kHz that the 40 kHz model resolves holds > 99 % of
it: raw-data check 0.3-0.6 % lower RMS, so no band-limiting is applied).
Loads: the heavier load is the "Low" label (slower, louder; see phm09_measured.csv).
Torques are assumed (free with --free ...,torque): an assumed nominal output
torque T_NOM for "Low" and mean inferred_relative_torque x T_NOM for "High".
Writes gearjax/data/phm09_fit.json (fit + leave-one-speed-out check).

    python scripts/calibrate_phm09.py [--out FIT.json] [--free damping,error_scale,gain,torque]
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

import gearjax  # noqa: F401
from gearjax.calibrate import CalibrationConfig, calibrate

ROOT = Path(__file__).resolve().parents[1]
TABLE = ROOT / "gearjax" / "data" / "phm09_measured.csv"
T_NOM = 25.0    # N m at the output shaft for the heavy ("Low") label: assumed (~0.8 kW at 30 Hz input)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(ROOT / "gearjax" / "data" / "phm09_fit.json"))
    ap.add_argument("--free", default="damping,error_scale,gain")
    ap.add_argument("--fs", type=float, default=40_000.0)
    ap.add_argument("--duration", type=float, default=0.04)
    ap.add_argument("--settle", type=float, default=0.04)
    ap.add_argument("--draws", type=int, default=2)
    ap.add_argument("--no-loso", action="store_true")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    df = pd.read_csv(TABLE, comment="#")
    rel = df.groupby("load_label")["inferred_relative_torque"].mean()
    torques = {lab: float(T_NOM * rel[lab]) for lab in rel.index}
    free = tuple(a.free.split(","))
    cfg = CalibrationConfig(preset="phm09_helical", free=free, channels=("input", "output"), grade=7, source="bgu",
                            fs_hz=a.fs, duration_s=a.duration, settle_s=a.settle, draws=a.draws, seed=0,
                            torques=torques, method="profile", max_iter=15, progress=True)
    res = calibrate(df, cfg)
    print("history", [round(v, 6) for v in res.loss_history], flush=True)
    print(f"fit: loss {res.loss:.4g}, {res.iterations} outer iterations, {res.n_solves} solves, {res.wall_s:.1f} s")
    for n in res.names:
        print(f"  {n:18s} {res.values[n]:.4g} +- {res.std_errors[n]:.2g}")
    print(f"  Gauss-Newton condition (log-parameters): {res.hessian_condition:.3g}")
    print(res.residuals.to_string(index=False))
    out = {}
    out["assumptions"] = {
        "T_nom_output_nm_heavy_label": T_NOM, "torque_start": torques,
        "heavy_label": "Low (slower by ~0.5 Hz, ~1.8x input RMS: labels look swapped)",
        "measured_rms": "rms_g of phm09_measured.csv (mean removed, 0-33 kHz); the 0-20 kHz model band holds "
                        "99.4-99.7 % of it (raw data), not band-limited",
        "speed": "nominal speed (30/40/50 Hz) used in the model; measured is 0.2-1.3 % lower",
        "grade": "DIN 7 (bgu source) nominal, scaled by the fitted error_scale",
    }
    loso = []
    if not a.no_loso:
        for s_out in sorted(df["nominal_speed_hz"].unique()):
            tr = df[df["nominal_speed_hz"] != s_out]
            r2 = calibrate(tr, dataclasses.replace(cfg, progress=False))
            model = r2.model()
            te = df[df["nominal_speed_hz"] == s_out].groupby(["load_label", "channel"])["rms_g"] \
                .apply(lambda v: float(np.exp(np.mean(np.log(v)))))
            for lab in sorted(df["load_label"].unique()):
                p = model.predict_rms(float(s_out), load_label=lab, draws=a.draws, seed=0)
                for ch in ("input", "output"):
                    m = te[(lab, ch)]
                    loso.append({"left_out_speed_hz": float(s_out), "load_label": lab, "channel": ch,
                                 "measured_rms_g": m, "predicted_rms_g": p[ch],
                                 "log_error": math.log(p[ch] / m)})
            print(f"LOSO {s_out:g} Hz: fit loss {r2.loss:.3g}; values " +
                  ", ".join(f"{k}={v:.3g}" for k, v in r2.values.items()))
        ld = pd.DataFrame(loso)
        print(ld.to_string(index=False))
        out["leave_one_speed_out"] = {"rows": ld.to_dict(orient="records"),
                                      "mean_abs_log_error": float(ld["log_error"].abs().mean()),
                                      "max_abs_log_error": float(ld["log_error"].abs().max())}
    out["script_wall_s"] = time.perf_counter() - t0
    res.save(a.out, extra=out)
    print(f"wrote {a.out}; mean |log error| {res.metrics['mean_abs_log_error']:.4f}; "
          f"end-to-end {out['script_wall_s']:.1f} s")


if __name__ == "__main__":
    main()
