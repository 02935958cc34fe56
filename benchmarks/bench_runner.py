"""Benchmark: the dataset runner against the bare method on the same samples, in one run
(issue 39, item 4). Kept draw-seconds per wall second, compile and set-up reported apart.

Spec (default): khk, DIN 7, 1 024 samples x 1 s at 50 kHz, random speeds (uniform 30-50
rps) and loads (uniform 5-20 N m), faults `healthy` and a spall on gear tooth 3 with a
random depth (uniform 0.3-1 of the default; `--faults none`: healthy draws only), the
modal method, vmap width 64.

- "bare": the samples' vmap blocks through `gearjax.datasets.simulate_samples` (draws,
  per-lane fault tables, the solver, the validity check: all a sample needs, no store, no
  Dask, no chunks), in N child processes each pinned to one core with XLA's intra-op
  threads off, each on its share of the blocks; each runs one block first (compile), then
  all are released together and timed to the last one done (as `bench_batch.py
  --processes`).
- "runner": `gearjax.datasets.generate(spec, workers=N)` into a temporary store: its
  summary's `kept_draw_seconds_per_s` (set-up and compile of each process left out), and
  its steady rate from the chunk markers' wall-clock stamps (the chunks after each
  worker's first: kept seconds over the span from their first start to their last end).

    python benchmarks/bench_runner.py [--samples 1024] [--faults spall|none] [--workers 2] [--vmap-width 64] [--duration 1]
        [--repeats 1] [--json]

With --repeats N the pairs run alternated and the median run of each is reported (each
run's figures are in the JSON): the machine's speed drifts by several % within minutes.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _pin import pin_to_core  # noqa: E402

_CHILD = os.environ.get("GEARJAX_BENCH_RUNNER_CHILD")
if _CHILD:                       # one core, XLA's intra-op threads off (before JAX starts)
    pin_to_core(int(_CHILD.split(":")[0]))

from _bench import close_children, release  # noqa: E402

SPEC = """
presets = ["khk"]
speeds_rps = {{dist = "uniform", low = 30.0, high = 50.0}}
loads_nm = {{dist = "uniform", low = 5.0, high = 20.0}}
grades = [7]
{faults}
draws = {draws}
duration_s = {duration}
fs_hz = {fs}
method = "modal"
seed = 39

[advanced]
vmap_width = {width}
"""


SPALL = ('faults = ["healthy", {type = "spall", wheel = "gear", tooth = 3, start = 0.2, end = 0.8, '
         'band_mm = [0.0, 4.0], depth_coef = {dist = "uniform", low = 0.3, high = 1.0}}]')


def _spec(a):
    import gearjax.datasets as D

    faults, draws = (SPALL, a.samples // 2) if a.faults == "spall" else ("", a.samples)
    return D.DatasetSpec.from_toml(SPEC.format(faults=faults, draws=draws, duration=a.duration, fs=a.fs,
                                               width=a.vmap_width))


def _blocks(spec):
    """The vmap blocks [a, b) of every (preset, grade, fault) group, in sample order."""
    W, G = spec.vmap_width, spec.group_size
    return [(a, min(a + W, g + G)) for g in range(0, spec.n_samples, G) for a in range(g, g + G, W)]


def child_main(a):
    """A bare-method child: its share of the blocks; one block first (compile), 'ready',
    then on 'go' all of its blocks, 'done <s>'."""
    from gearjax.datasets import simulate_samples

    i, n = (int(v) for v in _CHILD.split(":"))
    spec = _spec(a)
    mine = _blocks(spec)[i::n]
    simulate_samples(spec, range(*mine[0]))
    print("ready", flush=True)
    if sys.stdin.readline().strip() != "go":
        return
    t0 = time.perf_counter()
    for b in mine:
        simulate_samples(spec, range(*b))
    print(f"done {time.perf_counter() - t0:.6f} {sum(e - s for s, e in mine)}", flush=True)


def bare(a, n):
    """(wall seconds of the n children's blocks, samples): children released together."""
    procs = [subprocess.Popen([sys.executable, __file__, *sys.argv[1:]], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True, env={**os.environ, "GEARJAX_BENCH_RUNNER_CHILD": f"{i}:{n}"})
             for i in range(n)]
    try:
        for p in procs:
            if p.stdout.readline().strip() != "ready":
                raise RuntimeError(f"bench_runner child failed (exit {p.poll()})")
        t0 = time.perf_counter()
        release(procs)
        samples = 0
        for p in procs:
            line = p.stdout.readline().split()
            if not line or line[0] != "done":
                raise RuntimeError(f"bench_runner child failed (exit {p.poll()})")
            samples += int(line[2])
        return time.perf_counter() - t0, samples
    finally:
        close_children(procs)


def runner(a, n):
    """The runner's summary and its steady rate from the markers (module doc)."""
    import gearjax.datasets as D
    from gearjax.datasets import store as S

    spec = _spec(a)
    root = Path(tempfile.mkdtemp(prefix="bench_runner_"))
    try:
        t0 = time.perf_counter()
        s = D.generate(spec, root / "r.zarr", workers=n)
        wall = time.perf_counter() - t0
        recs = sorted(S.markers(root / "r.zarr").values(), key=lambda r: r["started_unix_s"])
    finally:
        shutil.rmtree(root, ignore_errors=True)
    first = {}
    for r in recs:
        first.setdefault(r["pid"], r["chunk"])
    later = [r for r in recs if r["chunk"] != first[r["pid"]]]
    steady = None                      # no chunk after each worker's first: no steady rate
    if later:
        span = max(r["simulated_unix_s"] for r in later) - min(r["started_unix_s"] for r in later)
        steady = round(sum(r["stop"] - r["start"] for r in later) * spec.duration_s / span, 2)
    return {"wall_s": round(wall, 1), "setup_and_compile_s": round(s["setup_and_compile_s"], 1),
            "chunk_size": s.get("chunk_size"), "chunks": len(recs),
            "kept_draw_s_per_s": round(s["kept_draw_seconds_per_s"], 2), "steady_kept_draw_s_per_s": steady}


def _median(rows: list) -> dict:
    """The run whose kept draw-s/s is the median (the lower middle one for an even count)."""
    return sorted(rows, key=lambda r: r["kept_draw_s_per_s"])[(len(rows) - 1) // 2]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1024, help="samples (with --faults spall: half healthy, half spall)")
    ap.add_argument("--faults", choices=("spall", "none"), default="spall",
                    help="spall: the fault axis of the module doc; none: healthy draws only")
    ap.add_argument("--workers", type=int, default=2, help="runner workers = bare processes")
    ap.add_argument("--vmap-width", type=int, default=64)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--fs", type=float, default=50_000.0)
    ap.add_argument("--repeats", type=int, default=1, help="bare/runner pairs, alternated; medians reported")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    if _CHILD:
        return child_main(a)
    groups = 2 if a.faults == "spall" else 1
    if a.samples % (groups * a.vmap_width):
        raise SystemExit(f"--samples {a.samples}: must be a multiple of {groups} x --vmap-width "
                         f"({groups * a.vmap_width})")
    bares, runs = [], []
    for _ in range(a.repeats):          # alternated, so that a drift of the machine hits both
        wall, samples = bare(a, a.workers)
        bares.append({"wall_s": round(wall, 2), "samples": samples,
                      "kept_draw_s_per_s": round(samples * a.duration / wall, 2)})
        runs.append(runner(a, a.workers))
    b, r = _median(bares), _median(runs)
    doc = {"benchmark": "bench_runner", "preset": "khk", "grade": 7, "faults": a.faults, "samples": a.samples, "duration_s": a.duration,
           "fs_hz": a.fs, "vmap_width": a.vmap_width, "workers": a.workers, "repeats": a.repeats,
           "bare": b, "runner": r, "bare_runs": bares, "runner_runs": runs,
           "ratio": round(r["kept_draw_s_per_s"] / b["kept_draw_s_per_s"], 3),
           "pair_ratios": [round(x["kept_draw_s_per_s"] / y["kept_draw_s_per_s"], 3) for x, y in zip(runs, bares)],
           "steady_ratio": (None if r["steady_kept_draw_s_per_s"] is None
                            else round(r["steady_kept_draw_s_per_s"] / b["kept_draw_s_per_s"], 3))}
    print(f"{'row':>8} {'kept draw-s/s':>14} {'steady':>8} {'wall s':>7} {'set-up+compile s':>17}", file=sys.stderr)
    print(f"{'bare':>8} {b['kept_draw_s_per_s']:>14.2f} {'':>8} {b['wall_s']:>7} {'(excluded)':>17}", file=sys.stderr)
    print(f"{'runner':>8} {r['kept_draw_s_per_s']:>14.2f} {r['steady_kept_draw_s_per_s']!s:>8} {r['wall_s']:>7} "
          f"{r['setup_and_compile_s']:>17}", file=sys.stderr)
    print(f"runner / bare: {doc['ratio']:.3f} (steady {doc['steady_ratio']}); each pair: {doc['pair_ratios']}",
          file=sys.stderr)
    print(json.dumps(doc, indent=None if not a.json else 1))


if __name__ == "__main__":
    main()
