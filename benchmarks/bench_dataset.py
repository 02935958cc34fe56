"""Benchmark dataset generation: throughput in-process vs `--workers 2`, compile separately.

Dataset: bgu_spur_17_38, 64 draws x 0.2 s at 50 kHz (grade 7, 20 rps, 10 N m, settle
0.05 s), vmap width 8, chunks of 16. The throughput is `kept_draw_seconds_per_s` of the
`generate` summary: seconds of kept signal per wall second, the Simulator builds and
JAX compiles (measured from JAX's compile events) left out; `..._incl_compile` keeps
them. Prints a table and a JSON line.
Usage: python benchmarks/bench_dataset.py [--draws N] [--workers N] [--chunk-size N] [--out DIR]
"""
from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np

import gearjax.datasets as D


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--draws", type=int, default=64)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--chunk-size", type=int, default=16)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    spec = D.DatasetSpec(presets=("bgu_spur_17_38",), speeds_rps=(20.0,), loads_nm=(10.0,), grades=(7,),
                         draws=a.draws, duration_s=0.2, settle_s=0.05, fs_hz=50_000.0, vmap_width=8)
    root = Path(tempfile.mkdtemp(prefix="ds_bench_")) if a.out is None else a.out
    root.mkdir(parents=True, exist_ok=True)
    res = {"preset": "bgu_spur_17_38", "samples": spec.n_samples, "duration_s": spec.duration_s,
           "fs_hz": spec.fs_hz, "vmap_width": spec.vmap_width, "chunk_size": a.chunk_size}
    keys = ("wall_s", "setup_and_compile_s", "kept_draw_seconds_per_s", "kept_draw_seconds_per_s_incl_compile",
            "samples_per_s")
    try:
        runs = {"inprocess": D.generate(spec, root / "inproc.zarr", chunk_size=a.chunk_size),
                f"workers{a.workers}": D.generate(spec, root / "workers.zarr", chunk_size=a.chunk_size,
                                                  workers=a.workers)}
        for name, s in runs.items():
            res.update({f"{name}_{k}": s[k] for k in keys})
        x = D.open_dataset(root / "inproc.zarr")["signals"].values
        y = D.open_dataset(root / "workers.zarr")["signals"].values
        res["bit_identical"] = bool(np.array_equal(x.view(np.uint32), y.view(np.uint32)))
        res["store_bytes"] = runs["inprocess"]["store_bytes"]
    finally:
        if a.out is None:
            shutil.rmtree(root, ignore_errors=True)
    w = max(len(k) for k in res)
    for k, v in res.items():
        print(f"{k:<{w}}  {v:.3f}" if isinstance(v, float) else f"{k:<{w}}  {v}")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
