"""Benchmark: peak memory (RSS) and throughput of a large dataset run, in process.

Default: `khk`, DIN 7 draws at 40 rps and 10 N m, N = 10 000 samples of 1 s at 50 kHz
(2 channels: 4 GB of float32 signals on disk), the modal solver, chunks chosen by the
runner (`auto_chunk_size`: they stream, one chunk in memory at a time). The peak RSS is
the process's high-water mark (`resource.getrusage(RUSAGE_SELF).ru_maxrss`, Linux: KiB),
sampled before and after; the issue's bound is 4 GB. Prints a table and a JSON line.

    python benchmarks/bench_dataset_memory.py [--draws 10000] [--duration 1] [--vmap-width 64] [--out DIR] [--keep]
                                           [--workers N] [--chunk-size N]

--workers N runs the chunks on N local Dask worker processes (`gearjax dataset --workers N`);
the peak RSS is then this (coordinating) process's alone.
"""
from __future__ import annotations

import argparse
import json
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path


def _rss_gib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="khk")
    ap.add_argument("--draws", type=int, default=10_000)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--fs", type=float, default=50_000.0)
    ap.add_argument("--vmap-width", type=int, default=64)
    ap.add_argument("--method", default="modal")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--keep", action="store_true", help="keep the store")
    ap.add_argument("--workers", type=int, default=None, help="local Dask worker processes (default: in process)")
    ap.add_argument("--chunk-size", type=int, default=None, help="samples per chunk (default: the runner's)")
    a = ap.parse_args(argv)
    rss0 = _rss_gib()
    import gearjax.datasets as D

    spec = D.DatasetSpec(presets=(a.preset,), speeds_rps=(40.0,), loads_nm=(10.0,), grades=(7,), draws=a.draws,
                         duration_s=a.duration, fs_hz=a.fs, vmap_width=a.vmap_width, method=a.method)
    root = Path(tempfile.mkdtemp(prefix="ds_mem_")) if a.out is None else a.out
    root.mkdir(parents=True, exist_ok=True)
    out = root / "big.zarr"
    try:
        t0 = time.perf_counter()
        s = D.generate(spec, out, chunk_size=a.chunk_size, workers=a.workers)
        wall = time.perf_counter() - t0
        res = {"benchmark": "dataset_memory", "preset": a.preset, "samples": spec.n_samples,
               "duration_s": a.duration, "fs_hz": a.fs, "channels": list(spec.channels), "method": a.method,
               "vmap_width": a.vmap_width, "chunk_size": s.get("chunk_size"), "chunks": s.get("chunks"),
               "store_gib": round(s["store_bytes"] / 2**30, 3), "wall_s": round(wall, 1),
               "workers": a.workers, "kept_draw_seconds_per_s": s["kept_draw_seconds_per_s"],
               "kept_draw_seconds_per_s_incl_compile": s.get("kept_draw_seconds_per_s_incl_compile"),
               "setup_and_compile_s": s.get("setup_and_compile_s"),
               "rss_before_gib": round(rss0, 3), "peak_rss_gib": round(_rss_gib(), 3), "bound_gib": 4.0 * 1e9 / 2**30}
    finally:
        if not a.keep:
            shutil.rmtree(root, ignore_errors=True)
    print(f"{'samples':>8} {'store GiB':>10} {'chunk':>6} {'peak RSS GiB':>13} {'draw-s/s':>9} {'wall s':>7}",
          file=sys.stderr)
    print(f"{res['samples']:>8} {res['store_gib']:>10} {res['chunk_size']!s:>6} {res['peak_rss_gib']:>13} "
          f"{res['kept_draw_seconds_per_s']:>9.2f} {res['wall_s']:>7}", file=sys.stderr)
    print(json.dumps(res))


if __name__ == "__main__":
    main()
