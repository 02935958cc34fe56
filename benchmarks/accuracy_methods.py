"""The two methods through the entry points (docs/performance.md, "Both methods through the
entry points"): `gearjax simulate --method modal|etdrk4` on a two-stage train and a crowned
pair, and the calibration's basis (tests/calib_problem.py) solved by the modal method, by
ETDRK4 at its default 10 us and at 2.5 us. Prints JSON, then a table.

    python benchmarks/accuracy_methods.py [--json OUT]
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def simulate_rows() -> list:
    from gearjax.cli import main

    rows = []
    for preset, extra in (("phm09_helical", []), ("khk", ["--crowning-um", "5"])):
        base = ["simulate", "--preset", preset, "--speed-rps", "40", "--load-nm", "20", "--grade", "6",
                "--duration-s", "0.04", "--fs", "20000", "--draws", "2", "--json"] + extra
        rms = {}
        for m in ("etdrk4", "modal"):
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                main(base + ["--method", m])
            rms[m] = json.loads(buf.getvalue())["rms_g"]
        rows.append({"case": f"simulate {preset}{' crowned 5 um' if extra else ''}",
                     "modal_vs_etdrk4_rms": {ch: rms["modal"][ch] / rms["etdrk4"][ch] - 1 for ch in rms["etdrk4"]}})
    return rows


def calibration_rows() -> list:
    import jax.numpy as jnp
    from calib_problem import BASE, table

    from gearjax.calibrate import CalibrationConfig, CalibrationProblem

    cfg = CalibrationConfig(**BASE, free=("damping", "error_scale", "gain"), method="profile")
    pred = {}
    for name, c in (("etdrk4_10us", cfg), ("etdrk4_2.5us", dataclasses.replace(cfg, max_step_us=2.5)),
                    ("modal", dataclasses.replace(cfg, solution_method="modal"))):
        p = CalibrationProblem(table(), c)
        u = jnp.asarray(p.u0)
        r, a = p.objective.predictions(u, p.gram(u))
        pred[name] = (np.asarray(r), np.asarray(a))
    ref = pred["etdrk4_2.5us"]
    return [{"case": f"calibration basis {k} vs etdrk4 2.5 us",
             "rms_rel": np.expm1(pred[k][0] - ref[0])[:, 0].tolist(),
             "order_amplitude_rel": np.expm1(pred[k][1] - ref[1])[:, 0].tolist()} for k in ("etdrk4_10us", "modal")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, help="also write the JSON here")
    a = ap.parse_args()
    rows = simulate_rows() + calibration_rows()
    text = json.dumps(rows, indent=1)
    print(text)
    if a.json:
        a.json.write_text(text)
    for r in rows:
        vals = r.get("modal_vs_etdrk4_rms") or {"rms (points)": r["rms_rel"]}
        print(f"{r['case']:48s} " + "  ".join(
            f"{k} {np.max(np.abs(v)) * 100 if isinstance(v, list) else v * 100:+.3f} %" for k, v in vals.items()))


if __name__ == "__main__":
    main()
