"""Benchmark the per-sample assembly axes of dataset specs against the plain path.

Dataset: khk, grade 7 (bgu tolerances), 20 rps, 10 N m, 32 draws x 0.2 s at 50 kHz,
settle 0.05 s, vmap width 8, chunks of 16, in this process. Variants:
- plain: no optional axis (the batched modal path);
- rig: bearing_stiffness_n_per_m log-uniform 5e7..1e9 N/m (one assembled system per sample);
- geometry: module 1.8..2.5 mm, helix 15..25 deg, face width 15..25 mm (one assembly, GMS
  and profile-error draw per sample);
- profiles: solver etdrk4 with a run-up to 30 rps and a 1 % speed fluctuation (and the
  same spec without profiles on etdrk4, its baseline).
Throughput: `kept_draw_seconds_per_s` of the `generate` summary (compile and Simulator
builds left out; the per-sample host assembly is inside it), and with compile.
Prints a JSON document and a table (`_bench.report`).
Usage: python benchmarks/bench_dataset_axes.py [--draws N] [--variants plain,rig,geometry,etdrk4,profiles]
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import gearjax.datasets as D  # noqa: E402
from _bench import report  # noqa: E402

BASE = """
presets = ["khk"]
speeds_rps = [20.0]
loads_nm = [10.0]
grades = [7]
draws = {draws}
duration_s = 0.2
settle_s = 0.05
fs_hz = 50000.0
channels = ["vertical", "horizontal"]
seed = 0
{extra}
[advanced]
vmap_width = 8
"""
VARIANTS = {
    "plain": "",
    "rig": 'bearing_stiffness_n_per_m = {dist = "log-uniform", low = 5e7, high = 1e9}',
    "geometry": 'module_mm = {dist = "uniform", low = 1.8, high = 2.5}\n'
                'helix_angle_deg = {dist = "uniform", low = 15.0, high = 25.0}\n'
                'face_width_mm = {dist = "uniform", low = 15.0, high = 25.0}',
    "etdrk4": 'method = "etdrk4"',
    "profiles": 'method = "etdrk4"\nspeed_end_rps = [30.0]\nspeed_fluct_pct = [1.0]',
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--draws", type=int, default=32)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    a = ap.parse_args()
    names = a.variants.split(",")
    for n in names:
        if n not in VARIANTS:
            raise SystemExit(f"--variants: unknown variant {n!r}; valid: {', '.join(VARIANTS)}")
    root = Path(tempfile.mkdtemp(prefix="ds_axes_bench_"))
    rows = []
    try:
        for n in names:
            spec = D.DatasetSpec.from_toml(BASE.format(draws=a.draws, extra=VARIANTS[n]))
            s = D.generate(spec, root / f"{n}.zarr", chunk_size=min(16, a.draws))
            rows.append({"variant": n, "kept_draw_s_per_s": s["kept_draw_seconds_per_s"],
                         "kept_draw_s_per_s_incl_compile": s["kept_draw_seconds_per_s_incl_compile"],
                         "samples_per_s": s["samples_per_s"], "wall_s": s["wall_s"]})
    finally:
        shutil.rmtree(root, ignore_errors=True)
    report("dataset_axes", rows, {"preset": "khk", "samples": a.draws, "duration_s": 0.2, "fs_hz": 50000.0,
                                  "vmap_width": 8})


if __name__ == "__main__":
    main()
