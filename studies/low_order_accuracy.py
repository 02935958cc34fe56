"""The simulation error in the low mesh orders against the whole band (docs/performance.md,
"The low mesh orders are a harder criterion than RMS"): bgu_spur_17_38, DIN 7 (seed 3),
10 N m, 50 kHz with oversample 4, 0.3 s kept after 0.2 s; ETDRK4 at 1.25 and 2.5 us and its
default, the modal method at its default and at 2 steps per sample, each against ETDRK4
at 0.625 us: the RMS of the waveform difference over the reference's RMS, for the whole
record and for the record low-passed to 5.5 mesh orders (a raised-cosine edge to 6.5, as `gearjax.features`).

    python studies/low_order_accuracy.py [SPEED_RPS]      # default 20
"""
from __future__ import annotations

import sys

import numpy as np

import gearjax as G


def main(speed: float = 20.0) -> None:
    train = G.get_train("bgu_spur_17_38")
    spec = G.ProfileErrorSpec(grade=7)
    fs = 50_000.0
    methods = {"ref (ETDRK4 0.625 us)": G.ETDRK4(max_step_us=0.625), "ETDRK4 1.25 us": G.ETDRK4(max_step_us=1.25),
               "ETDRK4 2.5 us": G.ETDRK4(max_step_us=2.5), "ETDRK4 default": G.ETDRK4(),
               "modal default": G.Modal(), "modal 2 steps/sample": G.Modal(steps_per_sample=2)}
    out = {}
    for name, m in methods.items():
        sim = G.Simulator(train, fs_hz=fs, duration_s=0.3, settle_s=0.2, channels=("vertical",), method=m,
                          oversample=4)
        out[name] = np.asarray(sim.simulate(speed, 10.0, spec=spec, seed=3).channels["vertical"])[0]
    f_mesh = 17 * speed

    def band(x):
        f = np.fft.rfftfreq(x.size, 1 / fs)
        lo, hi = 5.5 * f_mesh, 6.5 * f_mesh
        keep = np.where(f <= lo, 1.0, np.where(f >= hi, 0.0, 0.5 * (1 + np.cos(np.pi * (f - lo) / (hi - lo)))))
        return np.fft.irfft(np.fft.rfft(x - x.mean()) * keep, n=x.size)[2000:-2000]
    ref = out.pop("ref (ETDRK4 0.625 us)")
    print(f"{speed:g} rps: the band's share of the record's power {band(ref).var() / ref.var():.2e}")
    for name, x in out.items():
        whole = np.sqrt(np.mean((x - ref) ** 2)) / ref.std()
        low = np.sqrt(np.mean((band(x) - band(ref)) ** 2)) / band(ref).std()
        print(f"{name:22s} whole band {100 * whole:6.2f} %   0-6.5 mesh orders {100 * low:6.1f} %")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 20.0)
