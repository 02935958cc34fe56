"""Benchmark `gearjax.datasets.stream` against the dataset runner, in one process, one run.

The same spec twice: `generate` in process (a store, chunks of `--chunk-size`), then
`stream` of the same samples in batches of `--batch-size`, its compiled programs already
built by the store's run (so both figures leave compile out: the runner's summary
subtracts its compile time, the stream runs after it). Reports kept draw-seconds per
second of each, their ratio (the goal of issue 41: >= 0.9), and whether every sample of
the stream equals the store's bit for bit.
Spec: khk, DIN 7, 1 s records at 50 kHz (settle 0.1 s), random speed 10-40 rps and load
5-50 N m, `--draws` samples, vmap width 8.
Usage: python benchmarks/bench_stream.py [--draws 64] [--batch-size 16] [--chunk-size 16]
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import report  # noqa: E402

import gearjax.datasets as D  # noqa: E402

SPEC = """
presets = ["khk"]
speeds_rps = {{dist = "uniform", low = 10.0, high = 40.0}}
loads_nm = {{dist = "uniform", low = 5.0, high = 50.0}}
grades = [7]
draws = {draws}
duration_s = 1.0
settle_s = 0.1
fs_hz = 50000.0
channels = ["vertical"]
seed = 41

[advanced]
vmap_width = 8
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--draws", type=int, default=64)
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--chunk-size", type=int, default=16)
    a = ap.parse_args()
    spec = D.DatasetSpec.from_toml(SPEC.format(draws=a.draws))
    root = Path(tempfile.mkdtemp(prefix="stream_bench_"))
    try:
        s = D.generate(spec, root / "ref.zarr", chunk_size=a.chunk_size)
        t0 = time.perf_counter()
        got = [b["signals"] for b in D.stream(spec, a.batch_size, include_invalid=True)]
        wall = time.perf_counter() - t0
        y = np.concatenate(got)
        ref = D.open_dataset(root / "ref.zarr")["signals"].values
        same = bool(np.array_equal(y.view(np.uint32), ref.view(np.uint32)))
    finally:
        shutil.rmtree(root, ignore_errors=True)
    stream_rate = spec.n_samples * spec.duration_s / wall
    rows = [{"path": "generate (store)", "wall_s": s["wall_s"], "kept_draw_s_per_s": s["kept_draw_seconds_per_s"]},
            {"path": "stream (no store)", "wall_s": wall, "kept_draw_s_per_s": stream_rate}]
    report("stream", rows, {"samples": spec.n_samples, "batch_size": a.batch_size, "chunk_size": a.chunk_size,
                            "stream_over_store": stream_rate / s["kept_draw_seconds_per_s"],
                            "bit_identical": same})


if __name__ == "__main__":
    main()
