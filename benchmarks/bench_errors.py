"""Benchmark: draw profile errors and tabulate mesh excitations for a batch of draws.

Usage: python benchmarks/bench_errors.py [--preset khk] [--draws 1000] [--repeats 5] [--mode smooth]
Prints a table, then one JSON line. Compile time (first call) is reported separately
from the steady state (median of the repeats).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import jax

import gearjax  # noqa: F401  (float64)
from gearjax.mesh.deviations import ProfileErrorSpec, draw_profile_errors
from gearjax.mesh.excitation import build_excitation, draw_excitations, force_over_hunting_period, quadrature_for, table_for
from gearjax.presets import get_preset, gms_options_for


def _timed(f):
    t = time.perf_counter()
    jax.block_until_ready(f())
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="khk")
    ap.add_argument("--draws", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--mode", default="smooth")
    a = ap.parse_args()
    cfg = get_preset(a.preset)
    opts = gms_options_for(a.preset, mode=a.mode)
    spec = ProfileErrorSpec()
    pair = cfg.to_runtime()
    res = {"preset": a.preset, "mode": a.mode, "draws": a.draws, "repeats": a.repeats,
           "devices": str(jax.devices()), "cpu_count": os.cpu_count()}
    res["table_first_s"] = _timed(lambda: table_for(pair, opts).k)
    table = table_for(pair, opts)
    res["quadrature_first_s"] = _timed(lambda: quadrature_for(cfg, opts, table=table).Qt)
    res["quadrature_steady_s"] = statistics.median(
        _timed(lambda: quadrature_for(cfg, opts, table=table).Qt) for _ in range(a.repeats))
    quad = quadrature_for(cfg, opts, table=table)
    key = jax.random.key(0)
    one = lambda: build_excitation(quad, draw_profile_errors(key, cfg, spec)).P
    res["single_draw_first_s"] = _timed(one)
    res["single_draw_steady_s"] = statistics.median(_timed(one) for _ in range(max(a.repeats, 20)))
    keys = jax.random.split(jax.random.key(1), a.draws)
    batch = lambda: draw_excitations(keys, cfg, spec, opts, quad=quad).P
    res["batch_first_s"] = _timed(batch)
    ts = [_timed(batch) for _ in range(a.repeats)]
    res["batch_steady_s"] = statistics.median(ts)
    res["batch_steady_min_s"] = min(ts)
    res["per_draw_steady_ms"] = res["batch_steady_s"] / a.draws * 1e3
    exc = build_excitation(quad, draw_profile_errors(key, cfg, spec))
    res["force_hunting_period_first_s"] = _timed(lambda: force_over_hunting_period(exc, 64)[1])
    res["force_hunting_period_steady_s"] = statistics.median(
        _timed(lambda: force_over_hunting_period(exc, 64)[1]) for _ in range(a.repeats))
    res["hunting_period_meshes"] = exc.hunting_period
    print(f"{'quantity':36s} {'seconds':>10s}")
    for k, v in res.items():
        if k.endswith("_s"):
            print(f"{k:36s} {v:10.4f}")
    print(f"{'per_draw_steady_ms':36s} {res['per_draw_steady_ms']:10.4f}")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
