"""Bounded, load-aware calibration of `phm09_helical` to the measured PHM09 helical-1 table
(issue 17 items 2-4): RMS and mesh-order amplitudes of both accelerometers at 30/40/50 Hz
and both load labels; geometry by a profile scan; load ratios; leave-one-speed-out
(docs/calibration.md, "PHM09 (helical 1) fit"; `make calibrate`).

Measured: gearjax/data/phm09_measured.csv (rms_g: mean removed, 0-33 kHz; amp_oK: order
amplitudes, g 0-peak, at input-shaft order K; amp_oK_m1/_p1 are orders K -/+ 1). Targets:
the RMS (weight 1) and the orders 15, 16, 17 (the stage-1 mesh, 16 teeth, and its first
input-order sidebands; weight 0.03 each, `--order-weight`); the orders 7, 8, 9 (the stage-2
mesh, 24 teeth at 1/3 of the input speed, and its sidebands) are reported with weight 0:
the model puts 10-1000x less at them than measured at every geometry of the scan: the
stage-2 mesh (240-400 Hz) lies far below every mode of a rig without a housing, and the
sensors are wheel-centre accelerations (docs/calibration.md), so fitting them would only pull
the other parameters. Raising the
stage-1 order weight moves the orders little and the RMS much (docs/calibration.md).
Teeth as published (16:48, 24:40).

Bounds (each a physical range, not a fitting convenience):
- normal module 1.75-3 mm: the 16-tooth pinion on its 10 mm bore needs m_n >= 1.6 mm
  (root radius > bore / 0.95); 3 mm is the top of the issue's range;
- helix angle 10-30 deg: the usual range of industrial helical gears;
- both stages share module and helix angle: with 16 + 48 = 24 + 40 teeth they then have the
  same centre distance, the layout of a coaxial two-stage box;
- damping ratio 0.01-0.1 (modal, elastic: it does not brake the rotation);
- error scale 0.33-2.0 of the DIN 7 tolerances (bgu vectors): the DIN grades 4-9
  (f_Ha 3 -> 18 um against 9 um at grade 7);
- gains 0.1-10 per channel: the path from a wheel centre to a sensor on the shaft's
  retaining plate below the housing's resonances (no more than an order of magnitude);
- noise floors 0.001-0.3 g per channel: background (motor, bearings, electronics) below
  the quietest measured RMS (0.34 g);
- transmission path (free group "path", one resonance per channel: the housing mode that
  carries the bearing vibration to the accelerometer; `--no-path` fits without it):
  frequency 200 Hz - 10 kHz (the casing and cover modes of a small gearbox housing; the
  accelerometer's own mounted resonance lies above the 20 kHz model band), damping ratio
  0.01-0.3 (bolted cast housings 0.01-0.05, more where joints and several close modes
  act as one), static gain of the resonance 0.01-10 relative to the direct path; each
  fit starts the frequencies from every pair of PATH_STARTS_HZ (a multi-start of the
  inner minimisation, no solves: the frequency is multimodal);
- torque: the heavy label ("Low": slower, louder) is HELD at T_HEAVY = 100 N m at the
  output (an assumption: the challenge publishes no torque; 20 N m at the input, 3.8 kW at
  30 Hz). The model is linear in (load, error scale), and the damping frame "elastic" has
  no load-free drag, so (gains, torques, error scale) -> (gains / c, c torques, c scale) leaves
  every prediction unchanged: one torque must be given, and the data fix the others
  relative to it. The light label's torque is free in 0.5 N m - T_HEAVY.

Writes gearjax/data/phm09_fit.json (the fit, the geometry scan, identifiability, load
ratios and leave-one-speed-out).

    python studies/calibrate_phm09.py [--out FIT.json] [--order-weight W[,W...]] [--modules ...]
        [--helices ...] [--face-widths ...] [--no-loso] [--light-torque T] [--rms-without-orders 7,8,9]

--rms-without-orders K,...: a diagnostic (write it elsewhere with --out): the RMS targets, fitted
and predicted, leave those orders' lines out (measured: sqrt(rms^2 - sum amp^2 / 2); simulated:
the same with the model's line amplitudes); leave-one-speed-out then predicts that quantity
through the loss's own predictions at the fold's parameters, with the total RMS beside it.
"""
from __future__ import annotations

import argparse
import itertools
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

import gearjax  # noqa: F401
from gearjax.calibrate import CalibrationConfig, calibrate, calibrated_model
from gearjax.calibrate.problem import CalibrationProblem
from gearjax.calibrate.scan import geometry_grid, scan_geometry
from gearjax.data.phm09 import measured_table

ROOT = Path(__file__).resolve().parents[1]
T_HEAVY = 100.0             # N m at the output for the heavy ("Low") label: held (module doc)
HEAVY, LIGHT = "Low", "High"
ORDERS = (7.0, 8.0, 9.0, 15.0, 16.0, 17.0)
MODULES_MM = (1.75, 2.0, 2.5, 3.0)
HELIX_DEG = (10.0, 15.0, 20.0, 25.0, 30.0)
BOUNDS = {"damping": (0.01, 0.1), "error_scale": (0.33, 2.0), "f_Ha": (0.33, 2.0), "f_f": (0.33, 2.0),
          "random": (0.33, 2.0), "gain": (0.1, 10.0), "noise": (1e-3, 0.3), "torque": (0.5, T_HEAVY),
          "path_hz": (200.0, 10_000.0), "path_zeta": (0.01, 0.3), "path_gain": (0.01, 10.0)}
PATH_STARTS_HZ = (400.0, 900.0, 2000.0, 4500.0)
CHANNELS = ("input", "output")


def config(a) -> CalibrationConfig:
    errors = ("f_Ha", "f_f", "random") if a.split_terms else ("error_scale",)
    path = () if a.no_path else ("path",)
    light = a.light_torque                       # None: free
    torque = ("torque",) if light is None else ()
    return CalibrationConfig(
        preset="phm09_helical", free=("damping",) + errors + ("gain",) + torque + ("noise",) + path,
        channels=CHANNELS, grade=7, source="bgu", fs_hz=a.fs, duration_s=a.duration, settle_s=a.settle,
        oversample=a.oversample, draws=a.draws, seed=0, torques={HEAVY: T_HEAVY, LIGHT: 0.15 * T_HEAVY if light is None else light},
        hold_torques=(HEAVY,) if light is None else (HEAVY, LIGHT), bounds=BOUNDS,
        start={"damping": 0.05, "gain": 1.0, "noise": 0.05, "path_hz": 900.0, "path_zeta": 0.05, "path_gain": 1.0},
        orders=a.orders, order_weight=a.order_weight, rms_without_orders=a.rms_without_orders,
        damping_groups=a.damping_groups, method="profile", max_iter=a.max_iter, progress=False)


def path_starts(cfg: CalibrationConfig, pairs: bool) -> list:
    """Starts of the path's resonance frequencies (none without a path): each of
    PATH_STARTS_HZ on both channels, or (pairs) every pair of them."""
    if "path" not in cfg.free:
        return [{}]
    combos = itertools.product(PATH_STARTS_HZ, repeat=2) if pairs else ((f, f) for f in PATH_STARTS_HZ)
    return [{f"path_hz_{c}": f for c, f in zip(CHANNELS, pair)} for pair in combos]


def fit_all(problems: list, cfg: CalibrationConfig, grid: list, tags: list, log=print) -> tuple:
    """Fits of `problems` (the first on every measured speed, the others on subsets of them:
    leave-one-speed-out), each: geometry scan at the start damping (the path's frequencies
    started from each of PATH_STARTS_HZ), every pair of starts at its best geometry, then the
    damping-profiled fit from there. The scans share the first problem's solves (a subset's
    statistics are the first problem's at its speeds, `scan_geometry(subsets=...)`: the same
    numbers its own solves would give, no data of the left-out speed enter). Returns
    ([(result, scan table, geometry, problem) per problem], wall times [s]). The damping-profiled
    fit restarts its inner fit from every pair of path starts where its descent ends, and goes
    on from a better optimum (`calibrate(starts=...)`): the path's frequencies are multimodal,
    and the basin the pairs pick at the start damping need not be the best at the fitted one."""
    t0 = time.perf_counter()
    scans = scan_geometry(problems[0], grid, starts=path_starts(cfg, pairs=False), subsets=problems[1:])
    scans = scans if len(problems) > 1 else [scans]
    geoms = [{k: float(sc.loc[sc["loss"].idxmin(), k]) for k in grid[0]} for sc, _, _ in scans]
    wall = {"scan_s": time.perf_counter() - t0, "path_s": 0.0, "damping_s": []}
    log(f"scan of {len(grid)} geometries for {len(problems)} fits: {wall['scan_s']:.1f} s")
    for tag, (sc, _, _), g in zip(tags, scans, geoms):
        log(f"{tag}  scan: best {g}, loss {sc['loss'].min():.4f} (worst {sc['loss'].max():.4f})")
    best = [(p, u) for _, p, u in scans]
    if "path" in cfg.free:
        for g in [dict(t) for t in dict.fromkeys(tuple(g.items()) for g in geoms)]:
            t1 = time.perf_counter()
            ks = [k for k, gk in enumerate(geoms) if gk == g]
            subs = [k for k in ks if k > 0]
            again = scan_geometry(problems[0], [g], starts=path_starts(cfg, pairs=True),
                                  subsets=[problems[k] for k in subs])
            again = again if subs else [again]
            for k, (tab, p, u) in zip([0] + subs, again):
                if k in ks:
                    best[k] = (p, u)
                    log(f"{tags[k]}  path starts in pairs at {g}: loss {tab['loss'].iloc[0]:.4f}")
            wall["path_s"] += time.perf_counter() - t1
            log(f"  ({time.perf_counter() - t1:.1f} s)")
    out = []
    for tag, (sc, _, _), g, (p, u) in zip(tags, scans, geoms, best):
        t1 = time.perf_counter()
        res = calibrate(None, problem=p, u0=u, starts=path_starts(cfg, pairs=True) if "path" in cfg.free else None)
        wall["damping_s"].append(time.perf_counter() - t1)
        log(f"{tag}  damping-profiled fit: {res.iterations} iterations, {res.n_solves} solves, "
            f"{time.perf_counter() - t1:.1f} s")
        out.append((res, sc, g, p))
    return out, wall


def held_out_without_lines(full, fold_result, geometry: dict, speed: float) -> dict:
    """(label, channel) -> (measured, predicted) RMS [g] without the lines of
    `rms_without_orders` at the held-out speed: the fold's parameters on a problem of every
    speed at the fold's geometry (`full.with_geometry`), through the loss's own predictions
    (the simulated lines taken out as in the fit; the same draws)."""
    prob = full.with_geometry(geometry)
    x = np.array([fold_result.values[n] for n in prob.names])
    u = prob.to_u(x)
    lr = np.asarray(prob.objective.predictions(u, prob.gram(u))[0])
    t = prob.targets
    out = {}
    for i, pt in t.points.iterrows():
        if float(pt.speed_rps) == float(speed):
            for c, ch in enumerate(t.channels):
                out[(pt.load_label, ch)] = (math.exp(t.log_rms[i, c]), math.exp(lr[i, c]))
    return out


def order_table(prob, res) -> pd.DataFrame:
    """Measured and fitted order amplitudes [g, 0-peak] per point, channel and order."""
    u = prob.to_u(np.array([res.values[n] for n in prob.names]))
    _, la = prob.objective.predictions(u, prob.gram(u))
    la, meas = np.asarray(la), prob.targets.log_amp
    rows = []
    for i, p in prob.points.iterrows():
        for c, ch in enumerate(prob.channels):
            for o, k in enumerate(prob.targets.orders):
                rows.append({"speed_rps": p.speed_rps, "load_label": p.load_label, "channel": ch, "order": k,
                             "measured_g": math.exp(meas[i, c, o]), "fitted_g": math.exp(la[i, c, o])})
    t = pd.DataFrame(rows)
    t["log_residual"] = np.log(t["fitted_g"] / t["measured_g"])
    return t


def identifiability(res) -> dict:
    """Eigen-decomposition of the Gauss-Newton matrix J^T J in log-parameters: the
    combinations the data determine (large eigenvalues) and those they do not."""
    H = np.asarray(res.gn_hessian_log)
    if not np.all(np.isfinite(H)):
        return {"condition": float("inf"), "combinations": [], "note": "J^T J not finite"}
    w, V = np.linalg.eigh(H)
    combos = []
    for i in np.argsort(w)[::-1]:
        v = V[:, i] / np.max(np.abs(V[:, i]))
        terms = {n: round(float(c), 3) for n, c in zip(res.names, v) if abs(c) > 0.1}
        combos.append({"eigenvalue": float(w[i]), "log_combination": terms})
    return {"condition": float(w.max() / max(w.min(), 1e-300)), "combinations": combos}


def load_ratios(points: pd.DataFrame) -> pd.DataFrame:
    """Heavy / light RMS ratio per speed and channel, measured and fitted."""
    rows = []
    for (s, ch), g in points.groupby(["speed_rps", "channel"]):
        h, lt = g[g["load_label"] == HEAVY].iloc[0], g[g["load_label"] == LIGHT].iloc[0]
        m, f = h.measured_rms_g / lt.measured_rms_g, h.fitted_rms_g / lt.fitted_rms_g
        rows.append({"speed_rps": s, "channel": ch, "measured_ratio": m, "fitted_ratio": f, "rel_error": f / m - 1})
    return pd.DataFrame(rows)


def _floats(text: str) -> tuple:
    return tuple(float(k) for k in text.split(",") if k.strip())


def build_parser() -> argparse.ArgumentParser:
    """The script's options (also read by `benchmarks/bench_calibration.py`)."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(ROOT / "gearjax" / "data" / "phm09_fit.json"))
    ap.add_argument("--fs", type=float, default=40_000.0)
    ap.add_argument("--oversample", type=int, default=2)
    ap.add_argument("--duration", type=float, default=0.1)
    ap.add_argument("--settle", type=float, default=0.04)
    ap.add_argument("--draws", type=int, default=2)
    ap.add_argument("--order-weight", default="0,0,0,0.03,0.03,0.03",
                    help="one weight, or one per order (0: reported, not fitted)")
    ap.add_argument("--orders", default=",".join(f"{k:g}" for k in ORDERS),
                    help="input-shaft orders fitted (comma separated; empty: RMS only)")
    ap.add_argument("--damping-groups", type=int, default=1)
    ap.add_argument("--split-terms", action="store_true", help="one scale per error term (f_Ha, f_f, random)")
    ap.add_argument("--modules", default=",".join(f"{v:g}" for v in MODULES_MM), help="module grid [mm]")
    ap.add_argument("--helices", default=",".join(f"{v:g}" for v in HELIX_DEG), help="helix-angle grid [deg]")
    ap.add_argument("--face-widths", default="", help="face-width grid [mm] (empty: the preset's 20 mm)")
    ap.add_argument("--max-iter", type=int, default=15)
    ap.add_argument("--no-loso", action="store_true")
    ap.add_argument("--no-path", action="store_true", help="no transmission-path resonance (the fit before it)")
    ap.add_argument("--rms-without-orders", default="",
                    help="orders (of --orders) whose lines are taken out of the RMS, measured and simulated "
                         "(a diagnostic: e.g. 7,8,9, the stage-2 mesh line the model cannot make)")
    ap.add_argument("--light-torque", type=float, default=None,
                    help="hold the light label's torque at this value [N m at the output] (default: free)")
    return ap


def parse_args(argv=None) -> argparse.Namespace:
    """The options, the orders and order weights parsed to floats."""
    ap = build_parser()
    a = ap.parse_args(argv)
    lo, hi = BOUNDS["torque"]
    if a.light_torque is not None and not lo <= a.light_torque <= hi:
        ap.error(f"--light-torque = {a.light_torque:g} is outside its valid range [{lo:g}, {hi:g}] N m")
    a.orders = _floats(a.orders)
    a.rms_without_orders = _floats(a.rms_without_orders)
    w = _floats(a.order_weight)
    a.order_weight = w[0] if len(w) == 1 else w
    try:                                   # the configuration's own checks, before any work
        config(a).check()
    except ValueError as e:
        ap.error(str(e))
    return a


def main(argv=None):
    a = parse_args(argv)
    t0 = time.perf_counter()
    df = measured_table()
    cfg = config(a)
    axes = {"module_mm": _floats(a.modules), "helix_angle_deg": _floats(a.helices)}
    if _floats(a.face_widths):
        axes["face_width_mm"] = _floats(a.face_widths)
    grid = geometry_grid(**axes)
    left_out = [] if a.no_loso else sorted(float(v) for v in df["nominal_speed_hz"].unique())
    problems = [CalibrationProblem(df, cfg)] + [CalibrationProblem(df[df["nominal_speed_hz"] != s], cfg)
                                                for s in left_out]
    tags = ["fit"] + [f"LOSO {s:g} Hz" for s in left_out]
    print(f"fit: {len(grid)} geometries, then damping; {len(left_out)} leave-one-speed-out fits", flush=True)
    fits, wall = fit_all(problems, cfg, grid, tags)
    res, scan, geom, prob = fits[0]
    t_fit = wall["scan_s"] + wall["path_s"] + wall["damping_s"][0]     # the fit's own share: the scans are shared
    print(f"fit: loss {res.loss:.4g}, {res.iterations} outer iterations, {res.n_solves} solves, {t_fit:.1f} s")
    for n in res.names:
        print(f"  {n:14s} {res.values[n]:.4g} +- {res.std_errors[n]:.2g}")
    print(f"  geometry {geom}; Gauss-Newton condition (log-parameters, those not on a bound) "
          f"{res.hessian_condition:.3g}; on a bound: {', '.join(res.on_bound) or 'none'}")
    pts = res.residuals
    print(pts.to_string(index=False))
    ratios = load_ratios(pts)
    print(ratios.to_string(index=False))
    orders = order_table(prob, res) if cfg.orders else pd.DataFrame()
    if cfg.orders:
        print(orders.groupby("order")["log_residual"].agg(["median", "min", "max"]).to_string())
    ident = identifiability(res)
    for c in ident["combinations"]:
        print(f"  eig {c['eigenvalue']:.3g}: {c['log_combination']}")
    out = {"assumptions": {
        "T_output_nm_heavy_label_held": T_HEAVY, "heavy_label": HEAVY, "bounds": BOUNDS,
        "geometry_grid": axes,
        "orders": a.orders, "order_weight": a.order_weight, "rms_without_orders": a.rms_without_orders,
        "measured_rms": "rms_g of phm09_measured.csv (mean removed, 0-33 kHz)",
        "speed": "nominal speed (30/40/50 Hz) used in the model; measured is 0.2-1.3 % lower"},
        "geometry_scan": scan.to_dict(orient="records"), "identifiability": ident,
        "load_ratios": ratios.to_dict(orient="records"), "order_points": orders.to_dict(orient="records"),
        "fit_wall_s": t_fit, "stage_wall_s": wall}
    if left_out:
        loso = []
        for s_out, (r2, _, g2, _) in zip(left_out, fits[1:]):
            model = calibrated_model(r2)
            te = df[df["nominal_speed_hz"] == s_out].groupby(["load_label", "channel"])["rms_g"] \
                .apply(lambda v: float(np.exp(np.mean(np.log(v)))))
            without = held_out_without_lines(problems[0], r2, g2, s_out) if a.rms_without_orders else None
            for lab in (HEAVY, LIGHT):
                p = model.predict_rms(float(s_out), load_label=lab, draws=a.draws, seed=0)
                for ch in CHANNELS:
                    m = te[(lab, ch)]
                    row = {"left_out_speed_hz": float(s_out), "load_label": lab, "channel": ch,
                           "geometry": g2, "measured_rms_g": m, "predicted_rms_g": p[ch],
                           "rel_error": p[ch] / m - 1, "log_error": math.log(p[ch] / m)}
                    if without is not None:              # the diagnostic's own quantity first
                        mw, pw = without[(lab, ch)]
                        row = {**{k: row[k] for k in ("left_out_speed_hz", "load_label", "channel", "geometry")},
                               "measured_rms_g": mw, "predicted_rms_g": pw, "rel_error": pw / mw - 1,
                               "log_error": math.log(pw / mw), "measured_total_rms_g": m,
                               "predicted_total_rms_g": p[ch], "total_rel_error": p[ch] / m - 1}
                    loso.append(row)
            print(f"LOSO {s_out:g} Hz: fit loss {r2.loss:.3g}; " +
                  ", ".join(f"{k}={v:.3g}" for k, v in r2.values.items()), flush=True)
        ld = pd.DataFrame(loso)
        print(ld.drop(columns="geometry").to_string(index=False))
        out["leave_one_speed_out"] = {"rows": ld.to_dict(orient="records"),
                                      "max_abs_rel_error": float(ld["rel_error"].abs().max()),
                                      "mean_abs_log_error": float(ld["log_error"].abs().mean())}
    out["script_wall_s"] = time.perf_counter() - t0
    res.save(a.out, extra=out)
    print(f"wrote {a.out}; mean |log error| {res.metrics['mean_abs_log_error']:.4f}; fit {t_fit:.1f} s; "
          f"end-to-end {out['script_wall_s']:.1f} s")


if __name__ == "__main__":
    main()
