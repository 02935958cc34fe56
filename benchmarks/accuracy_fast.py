"""Accuracy of the modal solver (`gearjax.dynamics.modal`) against a converged reference:
the Simulator's ETDRK4 at a 2.5 us step (halving it changes the RMS by < 1e-4 here).

For every case (preset, profile-error grade): the same draws, speed and load, the
default settle time and channels; reported per case, as the worst over channels and
draws:
- rms_err_%: relative error of the RMS (mean removed) (criterion: 0.5 %);
- harm_err_%: the largest relative error of the ten largest mesh harmonics k f_mesh,j
  (all meshes, k f < fs/2) of the reference (amplitudes by projection over the kept
  signal, which spans whole input revolutions) (criterion: 1 %);
- err_rms_%: RMS of the sample-by-sample difference over the reference's RMS.
Rows: the modal solver at its default options in the phase of the reference, "state"
(the mesh phase follows the pinion's rotation: what the Simulator computes by default) and
"nominal" (the rigid rotation); --float32 adds the float32 path (state phase) against the
float64 reference.

    python benchmarks/accuracy_fast.py [--duration 0.5] [--draws 2] [--cases ...] [--json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import gearjax  # noqa: E402,F401
from gearjax.dynamics.modal import ModalSolver  # noqa: E402
from gearjax.dynamics.simulate import Simulator  # noqa: E402
from gearjax.mesh.deviations import ProfileErrorSpec  # noqa: E402
from gearjax.presets import get_train  # noqa: E402
from gearjax.random import draw_keys  # noqa: E402

CASES = {"bgu_ideal": ("bgu_spur_17_38", 0), "bgu_din7": ("bgu_spur_17_38", 7), "khk_din7": ("khk", 7),
         "phm09_din7": ("phm09_helical", 7)}
REF_STEP_US = 2.5
SPEED, LOAD = 40.0, 10.0


def harmonic_amplitudes(x, fs, freqs):
    """Amplitudes of x (..., T) at the given frequencies (projection)."""
    t = np.arange(x.shape[-1]) / fs
    x = x - x.mean(-1, keepdims=True)
    return np.abs(2.0 * np.mean(x[..., None, :] * np.exp(-2j * np.pi * np.asarray(freqs)[:, None] * t), -1))


def mesh_frequencies(train, speed, fs):
    out = []
    for st, ratio in zip(train.stages, _stage_ratios(train)):
        f = speed * ratio * st.geometry.teeth_pinion
        out += [k * f for k in range(1, int((0.5 * fs) // f) + 1)]
    return np.array(sorted(set(np.round(out, 9))))


def _stage_ratios(train):
    r, out = 1.0, []
    for st in train.stages:
        out.append(r)
        r *= st.geometry.teeth_pinion / st.geometry.teeth_gear
    return out


def compare(y, yr, fs, freqs, n_harm=10):
    """Worst-case metrics of y against the reference yr, both (draws, channels, T); a
    channel whose reference RMS is below 1e-6 of the largest (the axial acceleration of a
    spur pair: round-off) is left out."""
    keep = np.std(yr, -1).max(0) > 1e-6 * np.std(yr, -1).max()
    y, yr = y[:, keep], yr[:, keep]
    rms_e = np.std(y, -1) / np.std(yr, -1) - 1.0
    err = np.sqrt(np.mean((y - yr) ** 2, -1)) / np.std(yr, -1)
    a, ar = harmonic_amplitudes(y, fs, freqs), harmonic_amplitudes(yr, fs, freqs)
    worst = 0.0
    for d in range(y.shape[0]):
        for c in range(y.shape[1]):
            top = np.argsort(ar[d, c])[::-1][:n_harm]
            worst = max(worst, float(np.max(np.abs(a[d, c, top] / ar[d, c, top] - 1.0))))
    return {"rms_err_%": 100 * float(np.max(np.abs(rms_e))), "harm_err_%": 100 * worst,
            "err_rms_%": 100 * float(np.max(err))}


def run_case(name, preset, grade, duration, draws, fs, dtype_rows, seed=11, ref_step_us=REF_STEP_US, options=None):
    train = get_train(preset)
    out = []
    keys = draw_keys(seed, np.arange(draws))
    spec = ProfileErrorSpec(grade=grade) if grade else ProfileErrorSpec.ideal()
    sp, ld = np.full(draws, SPEED), np.full(draws, LOAD)
    freqs = mesh_frequencies(train, SPEED, fs)
    for phase in ("state", "nominal"):
        ref = Simulator(train, fs_hz=fs, duration_s=duration, max_step_us=ref_step_us, phase=phase)
        exc = ref.draw_excitations(keys, spec)
        t0 = time.perf_counter()
        if exc is None:
            yr = np.asarray(ref.run(SPEED, LOAD))[None].repeat(draws, 0)
        else:
            yr = np.asarray(ref.run_batch(jnp.asarray(sp), jnp.asarray(ld), exc))
        t_ref = time.perf_counter() - t0
        for dtype in (("float64",) + tuple(dtype_rows)) if phase == "state" else ("float64",):
            solver = ModalSolver(Simulator(train, fs_hz=fs, duration_s=duration, phase=phase), dtype=dtype,
                                 **(options or {}))
            y = np.asarray(solver.run_batch(sp, ld, exc), dtype=float)
            row = {"case": name, "preset": preset, "grade": grade or "ideal",
                   "fast_phase": solver.st.phase, "ref_phase": phase, "dtype": dtype,
                   "steps_per_sample": solver.st.S, "n_sub": solver.st.M, "block": solver.st.K,
                   **compare(y, yr, fs, freqs), "ref_s": round(t_ref, 1)}
            out.append(row)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=0.5)
    ap.add_argument("--draws", type=int, default=2)
    ap.add_argument("--fs", type=float, default=50_000.0)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--ref-step-us", type=float, default=REF_STEP_US,
                    help="the reference's ETDRK4 step (2.5: the issue's; 0.625: converged to 0.1 %% in harmonics)")
    ap.add_argument("--float32", action="store_true", help="also the float32 path (state phase)")
    ap.add_argument("--modal", default="", help="ModalSolver options, e.g. steps_per_sample=1,n_sub=16")
    ap.add_argument("--json", action="store_true", help="print only the JSON document")
    a = ap.parse_args(argv)
    options = {k: int(v) for k, v in (kv.split("=", 1) for kv in a.modal.split(",") if kv)}
    rows = []
    for name in a.cases.split(","):
        preset, grade = CASES[name]
        rows += run_case(name, preset, grade, a.duration, a.draws, a.fs, ("float32",) if a.float32 else (),
                         ref_step_us=a.ref_step_us, options=options)
        if not a.json:
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    doc = {"benchmark": "accuracy_fast", "reference": f"Simulator ETDRK4 at {a.ref_step_us} us", "options": options,
           "speed_rps": SPEED, "load_nm": LOAD, "duration_s": a.duration, "draws": a.draws, "fs_hz": a.fs,
           "criteria": {"rms_err_%": 0.5, "harm_err_%": 1.0}, "rows": rows}
    print(json.dumps(doc, indent=2))
    if not a.json:
        keys = ["case", "fast_phase", "ref_phase", "dtype", "steps_per_sample", "rms_err_%", "harm_err_%",
                "err_rms_%"]
        print()
        print("  ".join(f"{k:>12s}" for k in keys))
        for r in rows:
            print("  ".join(f"{r[k]:>12.3f}" if isinstance(r[k], float) else f"{str(r[k]):>12s}" for k in keys))


if __name__ == "__main__":
    main()
