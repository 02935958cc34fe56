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
# `GEARJAX_FAST=1`: 20 kHz, 0.2 s (khk) / 0.5 s (phm09) signals; full: 50 kHz, 2 s.
#
# **Anti-aliasing.** A simulated acceleration is the instantaneous value at each sample;
# a measuring system low-passes before it samples. The simulated signals hold mesh
# harmonics far above 10 kHz (driven through the train's high modes), which sampling at
# 20 kHz folds into the band: at 30 rps the PHM09 train's stage-1 harmonics 480 k Hz land
# on the 160 Hz grid (gcd(480, 20000)), i.e. at multiples of 26.67 output orders, where an
# earlier version of this notebook showed its strongest simulated peaks (26.7, 53.3, 106.7,
# 133.3). So every simulation here runs at `Q` x the analysis rate and is decimated with
# an anti-aliasing filter (`gearjax.signals.decimate`), dropping the filter's edges.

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

from gearjax.notebook import FAST, save  # noqa: E402  (GEARJAX_FAST, GEARJAX_FIG_DIR)


T0 = time.time()
FS = 20_000.0 if FAST else 50_000.0
Q = 8 if FAST else 4                # simulate at Q x FS, decimate (anti-aliased) to FS
TRIM = 40                           # decimated samples dropped at each end (filter edges)
PAD = (2 * TRIM + 2) / FS           # extra simulated time for them [s]
SPR = 256 if FAST else 512          # angular samples per input revolution
SPEED = 30.0                        # rps (the PHM09 record's nominal speed)
spec = ProfileErrorSpec(grade=7)


def output_order_spectrum(x, fs, speed_rps=None, tach=None, ratio=1.0, spr=SPR):
    """Angular resampling to the input shaft, order spectrum in OUTPUT orders (Hann)."""
    r = S.angular_resample(x, fs, tach=tach, speed_rps=speed_rps, samples_per_rev=spr)
    o, a = S.order_spectrum(r.x, spr, normalise_to="output", ratio=ratio, window="hann")
    return o, a, r.n_rev


def drawn_spectrum(x, fs, seg_revs, speed_rps=None, tach=None, ratio=1.0, spr=SPR):
    """The spectrum drawn (output orders): a long record (>= 3 x seg_revs input revolutions)
    averaged over seg_revs-revolution segments (`averaged_order_spectrum`: peaks over a
    smooth floor, not a wall of noise bins), a short one as `output_order_spectrum`."""
    r = S.angular_resample(x, fs, tach=tach, speed_rps=speed_rps, samples_per_rev=spr)
    if r.n_rev < 3 * seg_revs:
        o, a = S.order_spectrum(r.x, spr, normalise_to="output", ratio=ratio, window="hann")
        return o, a, f"{r.n_rev} revolutions, Hann"
    o, a = S.averaged_order_spectrum(r.x, spr, seg_revs)
    return o * ratio, a, f"mean of {seg_revs}-revolution segments over {r.n_rev}"


def band_limited(y):
    """A signal simulated at Q x FS, anti-aliased and decimated to FS, edges dropped."""
    return S.decimate(y, Q)[TRIM:-TRIM]


# %% [markdown]
# ## Simulated khk
#
# DIN7 errors, 30 rps, 15 N m; vertical acceleration. Angular resampling uses the simulated
# input speed (`speed_in` channel), as a tachometer would.

# %%
DUR_K = 0.2 if FAST else 2.0
sim_k = Simulator(get_train("khk"), fs_hz=Q * FS, duration_s=DUR_K + PAD, settle_s=0.05 if FAST else None,
                  channels=("vertical", "speed_in"))
rk = sim_k.simulate(SPEED, 15.0, spec=spec, seed=1)
ratio_k = 40 / 20
o_k, a_k, nrev_k = output_order_spectrum(band_limited(rk.channels["vertical"][0]), FS,
                                         speed_rps=band_limited(rk.channels["speed_in"][0]), ratio=ratio_k)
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

# drawn: the same spectrum, averaged over 4-input-revolution segments when the record is long (full mode)
o_kd, a_kd, how_k = drawn_spectrum(band_limited(rk.channels["vertical"][0]), FS, 4,
                                   speed_rps=band_limited(rk.channels["speed_in"][0]), ratio=ratio_k)
fig, ax = plt.subplots(figsize=(11, 4), constrained_layout=True)
plot_order_spectrum(o_kd, a_kd, mesh_k, sideband_spacing=(ratio_k, 1.0), ax=ax, n_sidebands=3,
                    order_range=(0, 130), db=True, label="simulated khk", color="m",
                    title=f"khk simulated (DIN7, {SPEED:g} rps, 15 N m): order spectrum, output orders ({how_k})")
save(fig, "fig16_khk_spectrum")
plt.show()

# %% [markdown]
# The mesh harmonics (blue) at 80 and 120 stand out; the fundamental (40) is weak, because
# the overlap ratio eps_beta = 1.17 nearly cancels the GMS fundamental (sampled at 20 kHz
# without anti-aliasing its line was 40x larger, almost all alias: 600 k Hz folds onto the
# 200 Hz grid, which holds 600 Hz). With DIN7 errors the tooth-to-tooth variation
# (repeating over the hunting period, one output revolution) gives sidebands at
# output-shaft orders (orange) and input-shaft orders (gray, spacing 2). An ideal profile
# would give the mesh harmonics only.
#
# ## PHM09 helical gearbox: simulated vs measured
#
# The load of the PHM09 records is not published. If the calibration of notebook 06 has
# been run (`gearjax/data/phm09_fit.json`), the **calibrated model** is simulated
# (`gearjax.calibrate.calibrated_model`: the fit's geometry, damping, damping frame, error
# scale, torque of the "High" label, channel gains and noise floors; simulated at Q x the
# rate without the fit's own oversampling, and decimated here); otherwise the
# uncalibrated model (3.5 N m, zeta 0.05, DIN7, gain 1).
# The simulated record is 15 input revolutions (fast) or 60 (full): 15 is the train's
# whole period with profile errors (hunting periods: 3 input revolutions for 16:48,
# 15 for 24:40), so every line falls on a bin.

# %%
from gearjax.calibrate import calibrated_model  # noqa: E402

fit_path = Path(gearjax.__file__).parent / "data" / "phm09_fit.json"
fit = json.loads(fit_path.read_text()) if fit_path.is_file() else None
DUR_P = (15 if FAST else 60) / SPEED
CH = ("input", "output")
if fit is not None:
    model = calibrated_model({**fit, "fs_hz": Q * FS, "duration_s": DUR_P + PAD, "oversample": 1})   # decimated below
    rp = model.simulate(SPEED, load_label="High", draws=1, seed=0)
    sim_p = {ch: band_limited(rp.channels[ch][0]) for ch in CH}
    print(f"calibrated model of {fit_path.name}: torque High {model.torque_nm_per_label['High']:.3g} N m, "
          f"damping {float(model.damping[0]):.3g} ({model.damping_frame}), error scale {model.spec.scale_f_f:.3g}, "
          f"gains " + ", ".join(f"{c} {model.gains[c]:.3g}" for c in CH))
else:
    print("no phm09_fit.json: uncalibrated (3.5 N m, zeta 0.05, DIN7, gain 1)")
    sim_pu = Simulator(get_train("phm09_helical"), fs_hz=Q * FS, duration_s=DUR_P + PAD,
                       settle_s=0.05 if FAST else None, channels=CH)
    rp = sim_pu.simulate(SPEED, 3.5, spec=spec, seed=0)
    sim_p = {ch: band_limited(rp.channels[ch][0]) for ch in CH}
spec_p = {}
for ch in CH:         # the fitted model's mesh phase follows the nominal rotation: resample at the nominal speed
    o_p, a_p, nrev_p = output_order_spectrum(sim_p[ch], FS, speed_rps=SPEED, ratio=5.0)
    spec_p[ch] = (o_p, a_p)
    a_p_mesh = S.mesh_harmonic_amplitudes(o_p, a_p, 40, 4, search_width=0.5)[1][:, 0]
    print(f"phm09 simulated {ch}: {nrev_p} input revolutions; amplitudes at output orders 40, 80, 120, 160: "
          + ", ".join(f"{v:.2e}" for v in a_p_mesh) + " g")

# with ideal gears the response repeats every stage-2 mesh (1/8 input revolution): its lines
# must sit at multiples of 40 output orders (tests/test_phm09_orders.py checks this too)
sim_i = Simulator(get_train("phm09_helical"), fs_hz=Q * FS, duration_s=6 / SPEED + PAD, settle_s=0.1,
                  channels=("input",))
r_i = S.angular_resample(band_limited(sim_i.simulate(SPEED, 3.5).channels["input"][0]), FS, speed_rps=SPEED,
                         samples_per_rev=SPR)
o_i, a_i = S.order_spectrum(r_i.x, SPR, normalise_to="output", ratio=5.0)   # rectangular: lines on bins
m_i = (o_i > 1) & (o_i < 250)
on_grid = float(np.sum(a_i[m_i & (np.abs(o_i - 40 * np.round(o_i / 40)) < 0.5)] ** 2) / np.sum(a_i[m_i] ** 2))
print(f"ideal gears, input channel: {100 * on_grid:.2f} % of the power (1-250 output orders) at multiples of 40")
assert on_grid > 0.99, "ideal-gear lines must sit at the mesh orders (multiples of 40 output orders)"

from gearjax.notebook import phm09_dir  # noqa: E402

rec = None if phm09_dir() is None else phm09_dir() / "helical 1_30hz_High_1.zip"
meas = {}
if rec is None:
    print("PHM09 records not found (set GEARJAX_PHM09_DIR): skipping the measured spectrum")
else:
    from gearjax.data.phm09 import load_run

    ds = load_run(rec)
    fs_m = ds.attrs["fs_hz"]
    tach = ds["tach"].values
    n = int(fs_m) if FAST else tach.size          # fast: 1 s of the 4 s record
    for ch in CH:
        o_m, a_m, nrev_m = output_order_spectrum(ds[ch].values[:n], fs_m, tach=tach[:n], ratio=5.0)
        meas[ch] = drawn_spectrum(ds[ch].values, fs_m, 10, tach=tach, ratio=5.0)   # drawn: the whole record, averaged
        a_m_mesh = S.mesh_harmonic_amplitudes(o_m, a_m, 40, 4, search_width=0.5)[1][:, 0]
        bg_m = np.median(a_m[(o_m > 5) & (o_m < 170)])
        print(f"measured {ch} ({rec.name}, {ds.attrs['measured_input_speed_hz']:.2f} Hz, {nrev_m} revolutions): "
              "amplitudes at output orders 40, 80, 120, 160: " + ", ".join(f"{v:.2e}" for v in a_m_mesh)
              + f" g (background {bg_m:.1e} g)")
        if ch == "input":
            assert a_m_mesh[1] > 5 * bg_m, "the measured input mesh (output order 80) must stand out"

fig, axs = plt.subplots(2, 1, figsize=(12, 8), sharex=True, constrained_layout=True)
for ax, ch in zip(axs, CH):
    plot_order_spectrum(*spec_p[ch], [40, 80, 120, 160], sideband_spacing=(5.0, 1.0), ax=ax, n_sidebands=2,
                        order_range=(0, 175), db=True, label="simulated phm09_helical (calibrated)" if fit else
                        f"simulated phm09_helical ({nrev_p} revolutions, Hann)", color="m",
                        title=f"PHM09 helical gearbox, {ch} accelerometer: order spectrum, output orders")
    if ch in meas:         # overlaid in dB; the axis then spans 80 dB below the higher of the two
        o_m, a_m, how_m = meas[ch]
        db_m = 20 * np.log10(np.maximum(a_m, 1e-300))
        ax.plot(o_m[o_m > 0], db_m[o_m > 0], "k", lw=0.7, zorder=2.5,
                label=f"measured (PHM09 helical 1, 30 Hz High; {how_m})")
        top = max(ax.get_ylim()[1] - 8.0, float(db_m[(o_m > 0) & (o_m <= 175)].max()))
        ax.set_ylim(top - 80.0, top + 8.0)
        ax.legend(loc="lower center", ncol=3, fontsize="x-small", framealpha=0.9)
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
# order spectrum (Hann window, dB re 1 g 0-peak; a long record
# averaged over segments of whole revolutions), which has the same peaks on a different scale.
# The measured spectrum also carries the idler mesh family (40 k) and components the model
# does not have (bearings, motor, sensor mounting).
#
# **Where the simulated energy is.** The simulated spectrum's strongest lines are not the
# mesh lines but 105-125 and ~170 output orders: Eq. 14's waviness term, 2.5 (16-tooth
# pinion) or 3.5 waves per profile with a random phase per tooth, puts the stage-1
# excitation's energy near 1.5 mesh orders (120 output orders at 30 rps; only 6 % of it on
# the mesh harmonics in a DIN7 draw), and ~170 orders is the 1016 Hz mode. The measured
# gearbox's mesh lines stand out instead, so its errors are more alike from tooth to tooth
# than the drawn ones. The fit matches RMS only; the mesh lines at 40 and 80 output orders
# remain well below the measured ones (numbers: docs/calibration.md, "PHM09 spectrum:
# orders").
