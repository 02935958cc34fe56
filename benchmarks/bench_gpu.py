"""Throughput on whatever device JAX picks (a GPU where one is installed: `pip install -e '.[gpu]'`),
at batches from 1 024 to 16 384 draws, float64 and float32: the modal method's rows of
`bench_batch.py` (khk DIN 7, 40 rps, 10 N m, 50 kHz, 1 s kept; one process), one run of
bench_batch per batch, gathered into one JSON document (`--out`, default out/bench_gpu.json)
and a table. Nothing here names a device: JAX's default backend is the one used, and the
JSON records it (`machine.devices`).

    python benchmarks/bench_gpu.py [--batches 1024,4096,16384] [--duration 1] [--preset khk] [--out FILE]

Memory: the outputs alone are batch x (settle + kept) x fs x channels values (16 384 draws of
1.2 s at 50 kHz, three channels: 24 GB in float64, 12 GB in float32); a batch that does not
fit is recorded with its error and the next one is run.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--batches", default="1024,4096,16384")
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--preset", default="khk")
    ap.add_argument("--grade", type=int, default=7)
    ap.add_argument("--fs", type=float, default=50_000.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default="out/bench_gpu.json")
    a = ap.parse_args(argv)
    try:
        batches = [int(b) for b in a.batches.split(",") if b]
    except ValueError:
        raise SystemExit(f"--batches = {a.batches!r} must be a comma list of integers")
    if not batches or min(batches) < 1:
        raise SystemExit(f"--batches = {a.batches!r} must list batch sizes >= 1")
    runs = []
    for b in batches:
        cmd = [sys.executable, str(HERE / "bench_batch.py"), "--preset", a.preset, "--grade", str(a.grade),
               "--batch", str(b), "--duration", str(a.duration), "--fs", str(a.fs), "--repeats", str(a.repeats),
               "--skip", "previous,rk4", "--json"]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode:
            runs.append({"batch": b, "error": (p.stderr.strip().splitlines() or ["exit %d" % p.returncode])[-1]})
            print(f"batch {b}: failed: {runs[-1]['error']}", file=sys.stderr)
            continue
        runs.append({"batch": b, **json.loads(p.stdout)})
    doc = {"benchmark": "bench_gpu", "preset": a.preset, "grade": a.grade, "fs_hz": a.fs, "kept_s": a.duration,
           "runs": runs}
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".part")
    tmp.write_text(json.dumps(doc, indent=2))
    tmp.replace(out)
    print(f"{'device':>12} {'batch':>7} {'dtype':>8} {'compile_s':>10} {'steady_s':>9} {'kept_draw_s_per_s':>18}")
    for r in runs:
        if "error" in r:
            print(f"{'':>12} {r['batch']:>7} {'':>8} failed: {r['error']}")
            continue
        dev = ",".join(r["machine"]["devices"])
        for row in r["rows"]:
            print(f"{dev[:12]:>12} {row['batch']:>7} {row['dtype']:>8} {row['compile_s']:>10} {row['steady_s']:>9} "
                  f"{row['kept_draw_s_per_s']:>18}")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
