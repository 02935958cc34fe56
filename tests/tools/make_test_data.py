"""Copy the small reference files the tests read from ../shared/reference/bgu-spur into
tests/data/bgu-spur (signals shortened to their first 0.25 s; 2 or 4 float32 columns kept
as in the source; the fault cases' GMS over the hunting cycle and faulted-pair stiffness
copied whole, tests/test_faults.py). Run from the repository root: `python tests/tools/make_test_data.py`."""
from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT.parent / "shared" / "reference" / "bgu-spur"
DST = ROOT / "tests" / "data" / "bgu-spur"
FS = 258_400.0
KEEP_S = 0.25
SMALL = ["s17_38_ideal_summary.txt", "s17_38_din7_seed1_summary.txt", "s17_38_din7_seeds.csv",
         "s17_38_gms_one_mesh_cycle_tip_relief_on.csv", "s17_38_gms_one_mesh_cycle_tip_relief_off.csv",
         "s17_38_keq_single_pair_tip_relief_on.csv"]
SIGNALS = {"s17_38_ideal_signal.f32": 3}


def main() -> int:
    if not SRC.is_dir():
        print(f"error: {SRC} is absent", file=sys.stderr)
        return 2
    DST.mkdir(parents=True, exist_ok=True)
    faults = [p.name for p in SRC.glob("*_fault_*_gms_cycle.csv")] + [p.name for p in SRC.glob("*_fault_*_keq_faulty.csv")]
    for name in (SMALL + [p.name for p in SRC.glob("*_summary.txt")] + [p.name for p in SRC.glob("*_errs_*_um.csv")]
                 + faults):
        shutil.copy2(SRC / name, DST / name)
    sigs = dict(SIGNALS)
    sigs.update({p.name: 4 for p in SRC.glob("*_signal.f32") if p.name not in SIGNALS})
    n = int(round(KEEP_S * FS))
    for name, cols in sigs.items():
        a = np.fromfile(SRC / name, "<f4").reshape(-1, cols)[:n]
        a.astype("<f4").tofile(DST / name.replace("_signal.f32", "_signal_short.f32"))
    print(f"wrote {len(list(DST.iterdir()))} files to {DST}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
