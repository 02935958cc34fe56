"""Convergence study of the multi-slice GMS (paper Sec. 3.2, Fig. 14) on `khk`.

GMS error (max over the mesh cycle of |GMS - GMS_ref| / mean GMS_ref) against the slice
width 10-1000 um ("paper" mode, Table-1 masks) and against the number of k'(lam)
evaluation points ("smooth" mode), with the compute time per GMS against slices per mm.
The reference is the smooth-mode integral on a 4097-point profile table.
Writes out/convergence/convergence.csv and convergence.png. Backs README.md, "Performance"
(the GMS convergence row).

    python studies/convergence.py [--out out/convergence] [--n-points 256]
"""
from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

import gearjax  # noqa: F401
from gearjax.presets import get_preset
from gearjax.mesh.gms import gms_cycle
from gearjax.mesh.stiffness import GMSOptions, PaperGMS


def _timed(cfg, opts, n):
    gms_cycle(cfg, opts, n)[1].block_until_ready()           # compile
    t0 = time.perf_counter()
    k = gms_cycle(cfg, opts, n)[1].block_until_ready()
    return np.asarray(k), time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="out/convergence")
    ap.add_argument("--n-points", type=int, default=256)
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = get_preset("khk")
    W_mm = cfg.face_width_mm
    ref, _ = _timed(cfg, GMSOptions(n_table=4097), a.n_points)
    err = lambda k: float(np.max(np.abs(k - ref)) / ref.mean())
    rows = []
    for w in (1000, 500, 300, 200, 100, 50, 30, 20, 15, 10):
        k, t = _timed(cfg, GMSOptions(method=PaperGMS(slice_width_um=float(w)), n_table=4097), a.n_points)
        rows.append({"mode": "paper", "slice_width_um": w, "slices_per_mm": 1000 / w,
                     "evaluations": int(W_mm * 1000 / w), "error": err(k), "time_s": t})
    for n in (9, 13, 17, 25, 33, 65, 129, 257):
        k, t = _timed(cfg, GMSOptions(n_table=n), a.n_points)
        rows.append({"mode": "smooth", "slice_width_um": "", "slices_per_mm": "", "evaluations": n,
                     "error": err(k), "time_s": t})
    with open(out / "convergence.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    from matplotlib.figure import Figure

    p = [r for r in rows if r["mode"] == "paper"]
    s = [r for r in rows if r["mode"] == "smooth"]
    fig = Figure(figsize=(11, 4), constrained_layout=True)
    ax = fig.subplots(1, 2)
    ax[0].loglog([r["evaluations"] for r in p], [r["error"] * 100 for r in p], "o-", label="paper (slices)")
    ax[0].loglog([r["evaluations"] for r in s], [r["error"] * 100 for r in s], "s-", label="smooth (table points)")
    ax[0].axhline(1.0, color="grey", ls="--", lw=0.8)
    ax[0].axvline(W_mm * 1000 / 15, color="grey", ls=":", lw=0.8)
    ax[0].set_xlabel("k' evaluations per contact line")
    ax[0].set_ylabel("GMS error [%]")
    ax[0].legend()
    ax[0].set_title("(a) discretisation error (khk)")
    ax[1].semilogx([r["slices_per_mm"] for r in p], [r["time_s"] * 1e3 for r in p], "o-")
    ax[1].set_xlabel("slices per mm")
    ax[1].set_ylabel("time per GMS [ms]")
    ax[1].set_title("(b) compute time, paper mode")
    fig.savefig(out / "convergence.png", dpi=120)
    for r in rows:
        print(r)


if __name__ == "__main__":
    main()
