"""Order tables of the group's eccentricity case for the tests (tests/data/bgu-spur).

Source: `../shared/reference/bgu-spur/s17_38_eccentricity20um_signal.f32` and
`s17_38_ideal_signal.f32` (the full kept records of the group's public spur model, run
unmodified in GNU Octave except the one field name its README notes; 17:38, 40 rps,
10 N m, 258 400 samples/s, 245 480 samples = 0.95 s = exactly one hunting cycle of 38
input revolutions). Written: `<case>_orders.csv` with, for each mesh harmonic h = 1..20,
the 0-peak amplitudes [g] of `vrt` and `hrz` at h x 680 Hz and at its first sidebands of
the input shaft (+-40 Hz) and of the output shaft (+-40 x 17 / 38 Hz), from the
rectangular-window spectrum of the whole record (every such frequency is a multiple of
the hunting frequency 40 / 38 Hz, so it lies exactly on a bin: no leakage).

Usage: python tests/tools/make_test_data_modulation.py   (needs ../shared)
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from gearjax.reference import order_table   # gearjax.signals.order_spectrum at the mesh harmonics and sidebands

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT.parent / "shared" / "reference" / "bgu-spur"
DST = ROOT / "tests" / "data" / "bgu-spur"
Z_P, Z_G, N_HARM = 17, 38, 20   # the record is Z_G = 38 input revolutions: bins of 1/38 order


def main() -> None:
    for case, ncol in (("s17_38_eccentricity20um", 4), ("s17_38_ideal", 3)):
        sig = np.fromfile(SRC / f"{case}_signal.f32", "<f4").reshape(-1, ncol).astype(np.float64)
        assert sig.shape[0] == 245_480
        rows = []
        tv, th = order_table(sig[:, 0], Z_P, Z_G, N_HARM), order_table(sig[:, 1], Z_P, Z_G, N_HARM)
        for i in range(N_HARM):
            rows.append([i + 1, (i + 1) * 680.0, *tv[i], *th[i]])
        head = ("harmonic,freq_hz,vrt_mesh,vrt_in_lower,vrt_in_upper,vrt_out_lower,vrt_out_upper,"
                "hrz_mesh,hrz_in_lower,hrz_in_upper,hrz_out_lower,hrz_out_upper")
        out = DST / f"{case}_orders.csv"
        np.savetxt(out, np.asarray(rows), delimiter=",", header=head, comments="", fmt="%.8g")
        print(f"{out}: rms vrt {np.std(sig[:, 0]):.3f} g")


if __name__ == "__main__":
    main()
