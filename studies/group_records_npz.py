"""The group's ten 17:38 records (tests/data/bgu-spur/*_signal_short.f32) as the minimal
.npz files `gearjax classify` reads (docs/learning.md): `vertical` (n,), scalars `fs_hz`
and `speed_rps`. The .f32 files are little-endian float32, 3 columns (ideal: vrt [g], hrz
[g], input speed [rps]) or 4 (the fourth the profile-error mesh force [N]), at 258 400
samples/s, 40 rps (tests/data/bgu-spur/README.md).

    python studies/group_records_npz.py OUT_DIR
    gearjax classify --model gearjax/data/spur_fault_classifier.npz --preset bgu_spur_17_38 OUT_DIR/*.npz
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "bgu-spur"
FS_HZ, SPEED_RPS = 258_400.0, 40.0
#: the ten records: file stem -> (what it is, the class a perfect classifier gives)
RECORDS = {"s17_38_ideal": ("ideal", "healthy"), "s17_38_din7_seed11": ("DIN 7 draw", "healthy"),
           "s17_38_slope9um": ("slope 9 um", "healthy"), "s17_38_form11um": ("form 11 um", "healthy"),
           "s17_38_eccentricity20um": ("eccentricity 20 um", "healthy"),
           "s17_38_fault_missing_tooth": ("missing tooth", "missing"),
           "s17_38_fault_tooth_breakage": ("tooth breakage", "breakage"),
           "s17_38_fault_partial_face": ("partial-face spall", "spall"),
           "s17_38_fault_through_face": ("through-face cut", "through"),
           "s17_38_fault_tooth_destruction": ("tooth destruction", "destruction")}


def load(stem: str) -> np.ndarray:
    """The vertical acceleration [g] of a record (float64)."""
    raw = np.fromfile(DATA / f"{stem}_signal_short.f32", dtype="<f4")
    cols = 3 if stem == "s17_38_ideal" else 4
    return raw.reshape(-1, cols)[:, 0].astype(np.float64)


def write(out_dir) -> list:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for stem in RECORDS:
        p = out / f"{stem}.npz"
        np.savez(p, vertical=load(stem), fs_hz=FS_HZ, speed_rps=SPEED_RPS)
        paths.append(p)
    return paths


if __name__ == "__main__":
    for p in write(sys.argv[1] if len(sys.argv) > 1 else "group_records"):
        print(p)
