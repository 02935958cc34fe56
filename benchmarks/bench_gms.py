"""Benchmark: GMS over one mesh cycle, one geometry and N geometries under vmap, both
modes; compile time separate from steady state. Prints JSON and a table.

    python benchmarks/bench_gms.py [--batch 1000] [--n-points 256]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import gearjax  # noqa: E402,F401
from _bench import report, timed  # noqa: E402
from gearjax.presets import get_preset  # noqa: E402
from gearjax.mesh.stiffness import GMSOptions, gms_method, mesh_stiffness, n_slices_for, stiffness_table  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--n-points", type=int, default=256)
    a = ap.parse_args(argv)
    cfg = get_preset("khk")
    tau = jnp.arange(a.n_points) / a.n_points
    rows = []
    for mode in ("smooth", "paper"):
        opts = GMSOptions(method=gms_method(mode))
        ns = n_slices_for(cfg, opts) if mode == "paper" else None

        def one(p):
            return mesh_stiffness(p, stiffness_table(p, opts), tau, opts, 4, ns)

        f1 = jax.jit(one)
        # paper mode holds (points x pairs x slices) per geometry: map in vmapped chunks
        fb = jax.jit(jax.vmap(one)) if mode == "smooth" else \
            jax.jit(lambda ps: jax.lax.map(one, ps, batch_size=25))
        pair = cfg.to_runtime()
        betas = jnp.linspace(15.0, 25.0, a.batch)
        pairs = jax.vmap(lambda b: get_preset("khk").to_runtime().__class__(
            **{**{k: getattr(pair, k) for k in pair.__dataclass_fields__}, "beta": jnp.deg2rad(b)}))(betas)
        c1, s1, _ = timed(f1, pair)
        cb, sb, _ = timed(fb, pairs, repeats=2)
        rows.append({"mode": mode, "n_points": a.n_points, "slices": ns or 0,
                     "one_compile_s": c1 - s1, "one_s": s1, "batch": a.batch,
                     "batch_compile_s": cb - sb, "batch_s": sb, "per_geometry_ms": sb / a.batch * 1e3})
    report("gms", rows, {"preset": "khk"})


if __name__ == "__main__":
    main()
