"""Regenerate gearjax/data/phm09_measured.csv from the PHM09 "helical 1" records.

Usage:  python tests/tools/make_phm09_table.py [--shared DIR] [--out CSV]

``--shared`` is the shared folder holding ``data/phm09-helical1/*.zip`` (default
``../shared`` relative to the repository root).  One row per run and channel
(input/output accelerometer): AC RMS in g, measured input-shaft speed from the
tachometer, and order-spectrum amplitudes (g, 0-peak) of the tach-resampled signal
at input-shaft orders 8, 16, 24, 32, 40, 48 with their +-1 order sidebands
(``amp_o16``, ``amp_o16_m1``, ``amp_o16_p1``, ...).

Gear orders (input shaft 16 T : idler 48 T, idler 24 T : output 40 T):
* order 16, 32, 48 = input mesh (16:48) harmonics 1-3;
* order 8 = idler mesh (24:40): idler turns at 16/48 = 1/3 of input speed, so its
  24 teeth mesh at 24/3 = 8 input orders; orders 8, 24, 40 are its odd harmonics
  (1, 3, 5) and are free of the input mesh, while 16, 32, 48 are shared by both
  meshes (idler-mesh harmonics 2, 4, 6 coincide with input-mesh harmonics 1-3).
* output shaft = 0.2 input orders; input-shaft sidebands are at +-1 order.

Load labels.  In every speed pair the "Low" runs turn ~0.50 Hz slower than the
"High" runs (e.g. 29.43 vs 29.93 Hz at 30 Hz nominal) and have ~1.8x the input
RMS, with much larger idler-mesh (order 8) amplitudes.  A heavier brake torque
both increases induction-motor slip and gear-mesh excitation, so the "Low" label
is very probably the *heavier* load (labels swapped).  Original labels are kept;
``inferred_relative_torque`` is 1.0 for the heavier level at each nominal speed and
slip_light/slip_heavy for the other, where slip = nominal - measured speed (Hz).
Assumptions (see gearjax.data.phm09.infer_relative_torque): open-loop V/f drive
whose synchronous speed equals the nominal speed; torque proportional to slip
frequency (linear torque-slip region); friction/windage counted in the torque.
The ratio (~0.12-0.17) is an order-of-magnitude estimate: an error of 0.05 Hz in
the assumed synchronous speed changes it by ~70 %, whereas the ranking (and the
~0.50 Hz, speed-independent slip difference = constant extra torque) is robust.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import sys
from pathlib import Path

import pandas as pd

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from gearjax.data import phm09  # noqa: E402

DATA_SUBDIR = Path("data") / "phm09-helical1"
DEFAULT_OUT = REPO / "gearjax" / "data" / "phm09_measured.csv"


def build_table(data_dir: Path) -> pd.DataFrame:
    """Long-format table (one row per run x channel) for all zips in ``data_dir``."""
    files = sorted(Path(data_dir).glob("*.zip"))
    if not files:
        raise SystemExit(f"no PHM09 .zip records found in {data_dir}")
    rows = [row for f in files for row in phm09.summarise_run(phm09.load_run(f))]
    table = pd.DataFrame(rows)
    table["inferred_relative_torque"] = phm09.infer_relative_torque(table)
    return table


def provenance(table: pd.DataFrame) -> list[str]:
    """The '#' comment lines written above the CSV header."""
    runs = table.drop_duplicates("run")
    lines = [
        "PHM09 helical 1 (healthy) gearbox: measured summary, long format (run x channel)",
        "source: PHM Society 2009 Data Challenge, labeled helical-1 records "
        f"({len(runs)} zips in shared/{DATA_SUBDIR.as_posix()}); http://www.phmsociety.org/competition/09",
        f"generated: {_dt.date.today().isoformat()} by tests/tools/make_phm09_table.py",
        f"fs_hz: {phm09.FS_HZ:.6f} (200 kHz / 3); accelerometer sensitivity 0.010 V/g "
        "(Endevco 6259M31): g = V / 0.010; tach 10 pulses/rev of input shaft",
        "rms_g: AC RMS (mean removed; the ~2.15 g DC offset is electrical) of the whole record",
        "amp_oK[_m1|_p1]: order-spectrum amplitude (g, 0-peak) at input-shaft order K (-1/+1), "
        "tach-resampled at 1024 samples/rev, whole revolutions, rectangular window",
        "orders: 16/32/48 = input mesh 16:48 x1-3; 8 = idler mesh 24:40 (idler at 1/3 input speed "
        "-> 24/3 = 8); 8/24/40 idler-mesh x1/3/5 only; 16/32/48 also idler-mesh x2/4/6",
        "load labels look swapped: 'Low' runs are ~0.50 Hz slower (more slip) and ~1.8x the input RMS",
        "inferred_relative_torque: 1.0 for the more heavily loaded level per nominal speed, else "
        "slip/slip_heavy, slip = nominal - measured speed (Hz)",
        "  assumes open-loop V/f drive with synchronous speed = nominal and torque proportional to "
        "slip frequency; order-of-magnitude only (0.05 Hz error in sync speed -> ~70 %)",
    ]
    for nom, g in runs.groupby("nominal_speed_hz"):
        sp = g.groupby("load_label")["measured_input_speed_hz"].mean()
        lines.append(f"  {nom:g} Hz: mean speed High {sp.get('High', float('nan')):.4f} Hz, "
                     f"Low {sp.get('Low', float('nan')):.4f} Hz")
    return ["# " + s for s in lines]


def write_table(table: pd.DataFrame, out: Path) -> None:
    """Write provenance comments + CSV (9 significant digits)."""
    with open(out, "w", newline="") as fh:
        fh.write("\n".join(provenance(table)) + "\n")
        table.to_csv(fh, index=False, float_format="%.9g")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--shared", type=Path, default=REPO.parent / "shared",
                   help="shared folder containing data/phm09-helical1 (default: ../shared)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output CSV path")
    a = p.parse_args(argv)
    data_dir = a.shared / DATA_SUBDIR
    table = build_table(data_dir)
    write_table(table, a.out)
    print(f"wrote {len(table)} rows to {a.out}")


if __name__ == "__main__":
    main()
