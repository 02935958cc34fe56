"""Does one fixed transmission path per accelerometer fit the PHM09 stage-2 mesh line at
both load labels? (issue 17; docs/calibration.md, "What limits it").

A line that one source drives (the stage-2 mesh, order 8 of the input shaft: 24 teeth at 1/3
of its speed) reaches the two accelerometers through two paths H_in(f), H_out(f), whatever
they are (housing, bearings, mounts): the ratio of its amplitudes on the two channels is
|H_in / H_out| at the line's frequency, the same at both loads, except for what moves that
frequency (the heavy label runs 1-2 % slower: the motor's slip). The script prints, from the
measured table (`gearjax/data/phm09_measured.csv`, both repeats):

1. per speed, label and repeat: the input / output amplitude ratio at orders 8, 16 and 24;
2. per speed and order: how much that ratio changes between the labels (Low / High), the
   labels' speed difference, and the largest damping ratio a single resonance may have to
   change one path's gain by the square root of that factor (the two paths sharing it) over
   that frequency shift (a lightly damped mode is the only linear way to move a ratio much
   over a small shift);
3. the same ratios of the stored fit (`gearjax/data/phm09_fit.json`, its `order_points`).

    python studies/phm09_order_paths.py          (a second; no simulation)
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

import gearjax
from gearjax.data.phm09 import measured_table

FIT = Path(gearjax.__file__).parent / "data" / "phm09_fit.json"
ORDERS = (8, 16, 24)


def sdof_gain(r, zeta):
    """|H| of a single resonance (any one of displacement / velocity / acceleration per
    force, up to a power of r, which moves a ratio over 1-2 % by 2-4 % only) at r = f / f_n."""
    return 1.0 / np.sqrt((1.0 - r ** 2) ** 2 + (2.0 * zeta * r) ** 2)


def max_gain_change(zeta: float, shift: float) -> float:
    """The largest |H(f)| / |H(f (1 - shift))| of a resonance over its frequency (either way)."""
    r = np.linspace(0.5, 1.5, 200_001)
    g = sdof_gain(r, zeta) / sdof_gain(r * (1.0 - shift), zeta)
    return float(max(g.max(), 1.0 / g.min()))


def largest_zeta(factor: float, shift: float) -> float:
    """The largest damping ratio whose resonance changes a gain by `factor` over `shift`
    (bisection in log zeta)."""
    if factor <= 1.0:
        return float("inf")
    lo, hi = 1e-6, 1.0
    for _ in range(60):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if max_gain_change(mid, shift) >= factor else (lo, mid)
    return float(lo)


def ratios(df: pd.DataFrame, value: str, index: list) -> pd.DataFrame:
    """input / output of `value` per index row."""
    w = df.pivot_table(index=index, columns="channel", values=value)
    return w["input"] / w["output"]


def main() -> int:
    df = measured_table()
    rows = []
    for o in ORDERS:
        r = ratios(df, f"amp_o{o}", ["nominal_speed_hz", "load_label", "repeat"])
        rows.append(r.rename(f"o{o}"))
    per_run = pd.concat(rows, axis=1)
    print("1. measured input / output amplitude ratio (g / g), per run")
    print(per_run.round(3).to_string())

    speed = df.groupby(["nominal_speed_hz", "load_label"]).measured_input_speed_hz.mean().unstack()
    med = per_run.groupby(level=["nominal_speed_hz", "load_label"]).median()
    fit = pd.DataFrame(json.loads(FIT.read_text())["order_points"])
    out = []
    for s in sorted(speed.index):
        shift = 1.0 - speed.loc[s, "Low"] / speed.loc[s, "High"]
        for o in ORDERS:
            change = med.loc[(s, "Low"), f"o{o}"] / med.loc[(s, "High"), f"o{o}"]
            f_sel = fit[(fit.speed_rps == s) & (fit.order == o)]
            fr = ratios(f_sel.rename(columns={"load_label": "label"}), "fitted_g", ["label"]) if len(f_sel) else None
            out.append({"speed_hz": s, "order": o, "line_hz": o * speed.loc[s, "High"],
                        "speed_shift": shift, "measured_low_over_high": change,
                        "largest_zeta_one_mode": largest_zeta(np.sqrt(max(change, 1 / change)), shift),
                        "fitted_low_over_high": None if fr is None else float(fr["Low"] / fr["High"])})
    table = pd.DataFrame(out)
    print("\n2./3. change of the input / output ratio between the labels (Low / High), measured and fitted;"
          "\n      the labels' speed shift, and the largest damping ratio one mode per path may have to make it")
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(json.dumps({"per_run": per_run.reset_index().to_dict(orient="records"),
                      "between_labels": table.to_dict(orient="records")}, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
