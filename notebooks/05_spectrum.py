# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 05 — Order spectra: mesh harmonics and sidebands (paper Sec. 3.4, Fig. 16)
#
# The paper compares simulated and measured spectra in the **order domain normalised to the
# output speed**, so that mesh harmonics sit at integer multiples of the output gear's
# tooth count, surrounded by sidebands at the output- and input-shaft orders (amplitude and
# frequency modulation). The paper's rigs (KHK, Motovario) are not public; we use
#
# - the simulated `khk` train (single stage 20:40: mesh at output order 40, input shaft at
#   output order 2);
# - the PHM 2009 Data Challenge helical gearbox (two stages 16:48 and 24:40), **measured**
#   (healthy record "helical 1", 30 Hz, high load) and **simulated** (`phm09_helical`,
#   whose tooth counts are the gearbox's and whose other dimensions are assumed). In output
#   orders: input mesh 80, idler mesh 40, input shaft 5, idler shaft 5/3, output shaft 1.
#
# The measured part needs the records in `shared/data/phm09-helical1/` (or
# `$GEARJAX_PHM09_DIR`); without them it is skipped with a message.
#
# `GEARJAX_FAST=1`: 20 kHz, 0.2 s (khk) / 0.25 s (phm09) signals; full: 50 kHz, 2 s.

# %%
import json
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import gearjax  # noqa: F401
from gearjax import signals as S
from gearjax.mesh.deviations import ProfileErrorSpec
from gearjax.plots.signals import plot_order_spectrum
from gearjax.dynamics.simulate import Simulator
from gearjax.presets import get_train

from gearjax._notebook import FAST, save  # noqa: E402  (GEARJAX_FAST, GEARJAX_FIG_DIR)


T0 = time.time()
FS = 20_000.0 if FAST else 50_000.0
SPR = 256 if FAST else 512          # angular samples per input revolution
SPEED = 30.0                        # rps (the PHM09 record's nominal speed)
spec = ProfileErrorSpec(grade=7)


def output_order_spectrum(x, fs, speed_hz=None, tach=None, ratio=1.0, spr=SPR):
    """Angular resampling to the input shaft, order spectrum in OUTPUT orders (Hann)."""
    r = S.angular_resample(x, fs, tach=tach, speed_hz=speed_hz, samples_per_rev=spr)
    o, a = S.order_spectrum(r.x, spr, normalise_to="output", ratio=ratio, window="hann")
    return o, a, r.n_rev


# %% [markdown]
# ## Simulated khk
#
# DIN7 errors, 30 rps, 15 N m; vertical acceleration. Angular resampling uses the simulated
# input speed (`speed_in` channel), as a tachometer would.

# %%
DUR_K = 0.2 if FAST else 2.0
sim_k = Simulator(get_train("khk"), fs_hz=FS, duration_s=DUR_K, settle_s=0.05 if FAST else None,
                  channels=("vertical", "speed_in"))
rk = sim_k.simulate(SPEED, 15.0, spec=spec, seed=1)
ratio_k = 40 / 20
o_k, a_k, nrev_k = output_order_spectrum(rk.channels["vertical"][0], FS, speed_hz=rk.channels["speed_in"][0],
                                         ratio=ratio_k)
mesh_k = [40, 80, 120]
tg, amp = S.mesh_harmonic_amplitudes(o_k, a_k, 40, 3, sidebands=2, sideband_spacing=1.0,
                                     search_width=0.3)
print(f"khk: {nrev_k} input revolutions; resolution {o_k[1]:.2f} output orders")
print("mesh harmonic h: amplitudes at h*40 + j (j = -2..2 output orders) [g]")
for h in range(3):
    print(f"  h={h + 1}: " + "  ".join(f"{t:.0f}:{v:.2e}" for t, v in zip(tg[h], amp[h])))
bg = np.median(a_k[(o_k > 5) & (o_k < 130)])
print(f"background (median amplitude) {bg:.2e} g; mesh/background at orders 40, 80, 120: "
      + ", ".join(f"{v / bg:.1f}" for v in amp[:, 2]))
assert amp[:, 2].max() > 2 * bg, "a mesh harmonic must stand out of the background"

fig, ax = plt.subplots(figsize=(11, 4), constrained_layout=True)
plot_order_spectrum(o_k, a_k, mesh_k, sideband_spacing=(ratio_k, 1.0), ax=ax, n_sidebands=3,
                    order_range=(0, 130), log=True, label="simulated khk", color="m",
                    title=f"khk simulated (DIN7, {SPEED:g} rps, 15 N m): order spectrum, output orders")
save(fig, "fig16_khk_spectrum")
plt.show()

# %% [markdown]
# The mesh harmonics (blue) at 40, 80, 120 stand out; with DIN7 errors the tooth-to-tooth
# variation (repeating over the hunting period, one output revolution) gives sidebands at
# output-shaft orders (orange) and input-shaft orders (gray, spacing 2). An ideal profile
# would give the mesh harmonics only.
#
# ## PHM09 helical gearbox: simulated vs measured
#
# The load of the PHM09 records is not published. If the calibration of notebook 06 has
# been run (`gearjax/data/phm09_fit.json`), its fitted torque of the "High" label, damping
# and channel gain are used; otherwise 3.5 N m (the assumed torque of the "High" label in
# notebook 06: the lighter load), zeta 0.05 and gain 1.

# %%
fit_path = Path(gearjax.__file__).parent / "data" / "phm09_fit.json"
fit = json.loads(fit_path.read_text()) if fit_path.is_file() else None
load_p, zeta_p, gain_p = 3.5, None, 1.0
if fit is not None:
    load_p = float(fit.get("torque_nm_per_label", {}).get("High", load_p))
    zeta_p = fit.get("damping")
    gain_p = float(fit.get("gain", {}).get("input", 1.0))
    print(f"using {fit_path.name}: torque High {load_p:.3g} N m, damping {zeta_p}, gain {gain_p:.3g}")
else:
    print("no phm09_fit.json: uncalibrated (3.5 N m, zeta 0.05, gain 1)")
DUR_P = 0.25 if FAST else 2.0
sim_p = Simulator(get_train("phm09_helical"), fs_hz=FS, duration_s=DUR_P, settle_s=0.05 if FAST else None,
                  channels=("input", "speed_in"), zeta=zeta_p)
rp = sim_p.simulate(SPEED, load_p, spec=spec, seed=1)
o_p, a_p, nrev_p = output_order_spectrum(gain_p * rp.channels["input"][0], FS, speed_hz=rp.channels["speed_in"][0],
                                         ratio=5.0)
a_p_mesh = S.mesh_harmonic_amplitudes(o_p, a_p, 40, 4, search_width=0.5)[1][:, 0]
print(f"phm09 simulated: {nrev_p} input revolutions; amplitudes at output orders 40, 80, 120, 160: "
      + ", ".join(f"{v:.2e}" for v in a_p_mesh) + " g")

from gearjax._notebook import phm09_dir  # noqa: E402

rec = None if phm09_dir() is None else phm09_dir() / "helical 1_30hz_High_1.zip"
if rec is None:
    print("PHM09 records not found (set GEARJAX_PHM09_DIR): skipping the measured spectrum")
    meas = None
else:
    from gearjax.data.phm09 import load_run

    ds = load_run(rec)
    fs_m = ds.attrs["fs_hz"]
    x = ds["input"].values
    tach = ds["tach"].values
    if FAST:                             # 1 s of the 4 s record
        n = int(fs_m)
        x, tach = x[:n], tach[:n]
    o_m, a_m, nrev_m = output_order_spectrum(x, fs_m, tach=tach, ratio=5.0)
    meas = (o_m, a_m)
    print(f"measured {rec.name}: {ds.attrs['measured_input_speed_hz']:.2f} Hz input, {nrev_m} revolutions used")
    a_m_mesh = S.mesh_harmonic_amplitudes(o_m, a_m, 40, 4, search_width=0.5)[1][:, 0]
    bg_m = np.median(a_m[(o_m > 5) & (o_m < 170)])
    print("measured amplitudes at output orders 40, 80, 120, 160: " + ", ".join(f"{v:.2e}" for v in a_m_mesh)
          + f" g (background {bg_m:.1e} g)")
    assert a_m_mesh[1] > 5 * bg_m, "the measured input mesh (output order 80) must stand out"

fig, ax = plt.subplots(figsize=(12, 4.5), constrained_layout=True)
if meas is not None:
    ax.plot(meas[0], meas[1], "k", lw=0.7, label="measured (PHM09 helical 1, 30 Hz High)")
plot_order_spectrum(o_p, a_p, [40, 80, 120, 160], sideband_spacing=(5.0, 1.0), ax=ax, n_sidebands=2,
                    order_range=(0, 175), log=True, label="simulated phm09_helical", color="m",
                    title="PHM09 helical gearbox, input accelerometer: order spectrum, output orders")
ax.set_ylim(bottom=1e-4)
save(fig, "fig16_phm09_spectrum")
plt.show()
print(f"notebook time {time.time() - T0:.1f} s")

# %% [markdown]
# **Reading (as in the paper).** In both spectra the mesh harmonics are recognised (blue),
# with sidebands at the output-shaft (orange) and input-shaft (gray) orders. The
# background and the relative heights of the harmonics differ: they depend on the
# transmission path and the natural frequencies, which differ between the model (the group's
# spur rig, assumed PHM09 dimensions) and the measured gearbox — exactly the paper's caveat
# ("discrepancies in the background line can be attributed to variations in the transmission
# path and natural frequencies"). The paper plots a PSD; we plot the amplitude-correct
# order spectrum (Hann window, g 0-peak), which has the same peaks on a different scale.
# The measured spectrum also carries the idler mesh family (40 k) and components the model
# does not have (bearings, motor, sensor mounting).
