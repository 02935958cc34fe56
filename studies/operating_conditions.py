#!/usr/bin/env python
"""Notebook 04's operating-condition study (paper Sec. 3.3, Fig. 15) in one or more damping
frames, with the numbers behind the paper's three conclusions (issue 17 item 0; docs/notebooks.md,
"Timed full-size run of notebook 04").

The study is the notebook's full size: `khk`, vertical channel, 6 speeds (15-100 rps) x
7 loads (5-350 N m), ideal + DIN7 (3 draws, keys fold_in(fold_in(key(2024), d), i)),
50 kHz, automatic settling + 0.5 s kept, one compiled `Simulator.run_batch` per frame.
damping_frame "elastic" (the preset's default: modal damping of the deformation rates) or
"absolute" (the group's model's convention: modal damping of the absolute velocities,
a viscous drag on the rotation; `gearjax.dynamics.train.RigConfig.damping_frame`).

    python studies/operating_conditions.py [--frames elastic,absolute] [--fast] [--json OUT]

Run time: ~2-4 min per frame on 2 shared CPU cores (full size).
"""
from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from gearjax.dynamics.simulate import Simulator
from gearjax.mesh.deviations import ProfileErrorSpec
from gearjax.presets import get_train


def study(frame: str, fast: bool = False) -> dict:
    if fast:
        speeds_, loads_, fs, dur, settle = [15.0, 60.0, 100.0], [5.0, 100.0, 350.0], 20_000.0, 0.05, 0.05
    else:
        speeds_ = [15.0, 30.0, 45.0, 60.0, 80.0, 100.0]
        loads_ = [5.0, 15.0, 25.0, 50.0, 100.0, 200.0, 350.0]
        fs, dur, settle = 50_000.0, 0.5, None
    train = get_train("khk")
    train = get_train("khk", rig=train.rig.replace(damping_frame=frame))
    sim = Simulator(train, fs_hz=fs, duration_s=dur, settle_s=settle)
    S, L = np.meshgrid(speeds_, loads_, indexing="ij")
    speeds, loads = S.ravel(), L.ravel()
    B = speeds.size
    spec = ProfileErrorSpec(grade=7)
    t0 = time.perf_counter()
    rms_ideal, rms_din7 = None, []
    for d in range(3):
        keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.fold_in(jax.random.key(2024), d), i))(jnp.arange(B))
        exc = sim.draw_excitations(keys, spec)
        if d == 0:
            rms_ideal = np.std(np.asarray(sim.run_batch(speeds, loads, tuple(x.scaled(0.0) for x in exc))), axis=-1)
        rms_din7.append(np.std(np.asarray(sim.run_batch(speeds, loads, exc)), axis=-1))
    wall = time.perf_counter() - t0
    ci = sim.channel_names.index("vertical")
    ideal = rms_ideal[:, ci].reshape(S.shape)
    din7 = np.stack(rms_din7)[:, :, ci].reshape((3,) + S.shape).mean(0)
    sp = np.array(speeds_)
    dlog = np.log(sp[1:] / sp[:-1])
    jump_i, jump_d = ideal[1:] / ideal[:-1], din7[1:] / din7[:-1]
    lo = min(2, len(loads_) - 1)
    out = {
        "frame": frame, "fast": fast, "speeds_rps": speeds_, "loads_nm": loads_, "wall_s": wall,
        "settle_s": sim.settle_s, "rms_ideal_g": ideal.tolist(), "rms_din7_g": din7.tolist(),
        # 1. speed
        "speed_growth_ideal": [float((ideal[-1] / ideal[0]).min()), float((ideal[-1] / ideal[0]).max())],
        "speed_growth_din7": [float((din7[-1] / din7[0]).min()), float((din7[-1] / din7[0]).max())],
        "exponent_ideal": (np.log(np.median(jump_i, 1)) / dlog).tolist(),
        "exponent_din7": (np.log(np.median(jump_d, 1)) / dlog).tolist(),
        "increasing_steps_ideal": float(np.mean(jump_i > 1)), "increasing_steps_din7": float(np.mean(jump_d > 1)),
        "largest_din7_step": [speeds_[int(np.argmax(np.median(jump_d, 1)))],
                              speeds_[int(np.argmax(np.median(jump_d, 1))) + 1]],
        # 2. load, ideal
        "load_growth_ideal": [float((ideal[:, -1] / ideal[:, 0]).min()), float((ideal[:, -1] / ideal[:, 0]).max())],
        "load_growth_din7": [float((din7[:, -1] / din7[:, 0]).min()), float((din7[:, -1] / din7[:, 0]).max())],
        "slope_ideal": np.polyfit(np.log(loads_), np.log(ideal.T), 1)[0].tolist(),
        "slope_din7": np.polyfit(np.log(loads_), np.log(din7.T), 1)[0].tolist(),
        # 3. masking at low load
        "low_load_ratio_ideal": (ideal[:, lo] / ideal[:, 0]).tolist(),
        "low_load_ratio_din7": (din7[:, lo] / din7[:, 0]).tolist(),
        "din7_over_ideal_low": (din7[:, 0] / ideal[:, 0]).tolist(),
        "din7_over_ideal_high": (din7[:, -1] / ideal[:, -1]).tolist(),
    }
    return out


def _rng(v):
    return f"{min(v):.2f}-{max(v):.2f}"


def summary(r: dict) -> str:
    s = r["speeds_rps"]
    steps = ", ".join(f"{a:g}->{b:g}: {p:.1f}/{q:.1f}" for a, b, p, q in
                      zip(s[:-1], s[1:], r["exponent_ideal"], r["exponent_din7"]))
    lo_load = r["loads_nm"][min(2, len(r["loads_nm"]) - 1)]
    return "\n".join([
        f"[{r['frame']}] study {r['wall_s']:.0f} s, settle {r['settle_s']:.3f} s",
        f"  1. RMS({s[-1]:g})/RMS({s[0]:g} rps): ideal x{r['speed_growth_ideal'][0]:.1f}-x{r['speed_growth_ideal'][1]:.1f}, "
        f"DIN7 x{r['speed_growth_din7'][0]:.1f}-x{r['speed_growth_din7'][1]:.1f}; increasing steps ideal "
        f"{100 * r['increasing_steps_ideal']:.0f} %, DIN7 {100 * r['increasing_steps_din7']:.0f} %; "
        f"largest DIN7 step {r['largest_din7_step'][0]:g}->{r['largest_din7_step'][1]:g} rps",
        f"     local exponent p (ideal/DIN7): {steps}",
        f"  2. RMS({r['loads_nm'][-1]:g})/RMS({r['loads_nm'][0]:g} N m): ideal x{_rng(r['load_growth_ideal'])}, "
        f"DIN7 x{_rng(r['load_growth_din7'])}; log-log slope ideal {_rng(r['slope_ideal'])}, "
        f"DIN7 {_rng(r['slope_din7'])}",
        f"  3. {r['loads_nm'][0]:g}->{lo_load:g} N m: ideal x{_rng(r['low_load_ratio_ideal'])}, "
        f"DIN7 x{_rng(r['low_load_ratio_din7'])}; DIN7/ideal at {r['loads_nm'][0]:g} N m "
        f"{_rng(r['din7_over_ideal_low'])}, at {r['loads_nm'][-1]:g} N m {_rng(r['din7_over_ideal_high'])}",
    ])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", default="elastic,absolute")
    ap.add_argument("--fast", action="store_true", help="the notebook's fast size (3 x 3, 20 kHz)")
    ap.add_argument("--json", help="write the results there")
    args = ap.parse_args(argv)
    res = []
    for frame in args.frames.split(","):
        r = study(frame.strip(), args.fast)
        print(summary(r), flush=True)
        res.append(r)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
