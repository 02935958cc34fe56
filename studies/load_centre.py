"""The moving load centre against the fixed one (`Simulator(load_centre=...)`; docs/faults.md,
"Helical: the load centre moves across the face", and README.md).

Usage: python studies/load_centre.py [--json] [--duration 0.1]

For khk and phm09_helical (stage 1), healthy and ideal, 40 rps, 10 N m, 50 kHz: how far
the contact's stiffness centre E_k[u] moves across the face over a mesh cycle
(`load_moments_cycle`, smooth mode) and its RMS spread sqrt(E_k[u^2]); and the RMS of the
vertical, axial and tilt channels with the fixed centre (the group's model: E[z] = 0,
E[z^2] = W^2/12) and the moving one. Then khk with a band spall (lost contact, 0-4 mm from
the leading face, pinion tooth 0): the tilt response with the moving centre, healthy vs
faulted, over the pinion's revolution.
"""
from __future__ import annotations

import argparse
import json

import jax.numpy as jnp
import numpy as np

CHANNELS = ("vertical", "axial", "acc_phi_pinion", "acc_psi_pinion", "acc_phi_gear", "acc_psi_gear")


def _names(train):
    """The channels of CHANNELS on this train (the first stage's wheels)."""
    p, g = train.mesh_wheels()[0]
    return [c.replace("pinion", p) if c.endswith("pinion") else c.replace("gear", g) if c.endswith("gear") else c
            for c in CHANNELS]


def _rms(train, duration, faults=None, **kw):
    from gearjax import Simulator

    sim = Simulator(train, fs_hz=50_000.0, duration_s=duration, settle_s=0.1, channels=_names(train), faults=faults,
                    **kw)
    y = np.asarray(sim.run_batch(jnp.full(1, 40.0), jnp.full(1, 10.0), None))[0]
    return {c: float(np.std(v)) for c, v in zip(CHANNELS, y)}


def run(duration: float = 0.1) -> dict:
    from gearjax import get_train
    from gearjax.mesh import faults as F
    from gearjax.mesh.stiffness import GMSOptions, load_moments_cycle

    out = {}
    for preset in ("khk", "phm09_helical"):
        train = get_train(preset)
        cfg = train.stages[0].geometry
        _, m1, m2 = load_moments_cycle(cfg, GMSOptions(), 512)
        m1, m2 = np.asarray(m1) * 1e3, np.sqrt(np.asarray(m2)) * 1e3
        fixed, moving = _rms(train, duration), _rms(train, duration, load_centre="moving")
        out[preset] = {"face_width_mm": cfg.face_width_mm, "centre_min_mm": float(m1.min()),
                       "centre_max_mm": float(m1.max()), "spread_min_mm": float(m2.min()),
                       "spread_max_mm": float(m2.max()), "spread_fixed_mm": cfg.face_width_mm / 12**0.5,
                       "rms_fixed": fixed, "rms_moving": moving,
                       "rel_change": {c: moving[c] / fixed[c] - 1.0 for c in CHANNELS}}
    f = F.FaceFault(wheel="pinion", tooth=0, start=0.3, end=0.6, depth_coef=0.5, band_mm=(0.0, 4.0))
    train = get_train("khk")
    dur = max(duration, 1.0 / 40.0)                      # one pinion revolution at least
    healthy, faulty = (_rms(train, dur, load_centre="moving", faults=fl) for fl in (None, [[f]]))
    fixed_faulty = _rms(train, dur, faults=[[f]])
    out["khk_band_spall"] = {"fault": F.fault_spec(f), "duration_s": dur, "rms_moving_healthy": healthy,
                             "rms_moving_faulty": faulty, "rms_fixed_faulty": fixed_faulty}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--duration", type=float, default=0.1)
    a = ap.parse_args(argv)
    res = run(a.duration)
    if a.json:
        print(json.dumps(res, indent=1))
        return 0
    for preset in ("khk", "phm09_helical"):
        r = res[preset]
        print(f"{preset}: load centre {r['centre_min_mm']:+.3f} .. {r['centre_max_mm']:+.3f} mm from the face centre "
              f"(W {r['face_width_mm']:g} mm); spread sqrt(E[u^2]) {r['spread_min_mm']:.3f} .. {r['spread_max_mm']:.3f} mm "
              f"(fixed {r['spread_fixed_mm']:.3f})")
        print("  | channel | fixed | moving | change |")
        for c in CHANNELS:
            print(f"  | {c} | {r['rms_fixed'][c]:.4g} | {r['rms_moving'][c]:.4g} | {100 * r['rel_change'][c]:+.2f} % |")
    b = res["khk_band_spall"]
    print(f"khk, {b['fault']}, {b['duration_s']:.3f} s:")
    print("  | channel | moving healthy | moving faulty | fixed faulty |")
    for c in CHANNELS:
        print(f"  | {c} | {b['rms_moving_healthy'][c]:.4g} | {b['rms_moving_faulty'][c]:.4g} | {b['rms_fixed_faulty'][c]:.4g} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
