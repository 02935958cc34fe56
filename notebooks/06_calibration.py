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
# # 06 — Calibrating the model to the PHM09 gearbox, step by step
#
# The paper validates the model qualitatively (spectra and RMS trends, Sec. 3.4). With a
# differentiable simulator we can go one step further and *fit* the uncertain parameters
# to measured vibration levels. Data: the healthy PHM 2009 helical gearbox ("helical 1"),
# summarised in `gearjax/data/phm09_measured.csv` (RMS per record and channel). Model:
# `phm09_helical` (the gearbox's tooth counts; the other dimensions assumed).
#
# Steps: (1) the measured table; (2) the loads (not published: inferred from the motor
# slip, relative only); (3) a calibration run with `gearjax.calibrate` (free: modal
# damping, a profile-error scale, one gain per channel); (4) the shipped fit
# `gearjax/data/phm09_fit.json` (made by `scripts/calibrate_phm09.py`), if present.
#
# `GEARJAX_FAST=1`: a 1-iteration fit on short signals at two of the three speeds (it shows the mechanics, it does
# not converge); full: the settings of `scripts/calibrate_phm09.py` without the
# leave-one-speed-out check.

# %%
import json
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

import gearjax
from gearjax.calibrate import CalibrationConfig, calibrate
from gearjax.plots.signals import plot_rms_vs_speed

from gearjax._notebook import FAST, save  # noqa: E402  (GEARJAX_FAST, GEARJAX_FIG_DIR)


T0 = time.time()
DATA = Path(gearjax.__file__).parent / "data"

# %% [markdown]
# ## 1. The measured table
#
# One row per record and accelerometer channel: AC RMS in g of the raw 4 s record, and
# order amplitudes. Three nominal speeds (30, 40, 50 Hz), two load labels, two repeats.

# %%
df = pd.read_csv(DATA / "phm09_measured.csv", comment="#")
print(df[["run", "nominal_speed_hz", "load_label", "measured_input_speed_hz", "channel", "rms_g"]].to_string(index=False))
fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
for ax, ch in zip(axes, ("input", "output")):
    plot_rms_vs_speed(df, ax=ax, channel=ch)
save(fig, "phm09_measured_rms")
plt.show()

# %% [markdown]
# ## 2. Loads
#
# The PHM09 loads are labels ("High", "Low"), not torques. The induction motor's speed
# droop (slip) is roughly proportional to its torque, so the slip ratio gives a *relative*
# torque per label (`infer_relative_torque`, in the table). The label with the larger slip
# is "Low" — the heavier load, slower and louder: the labels look swapped. The absolute
# scale is an assumption: 25 N m at the output for the heavy label (as
# `scripts/calibrate_phm09.py`).

# %%
rel = df.groupby("load_label")["inferred_relative_torque"].mean()
T_NOM = 25.0
torques = {lab: float(T_NOM * rel[lab]) for lab in rel.index}
print("relative torque per label:", rel.round(3).to_dict())
print("assumed torques [N m]:", {k: round(v, 2) for k, v in torques.items()})
assert rel.max() == 1.0

# %% [markdown]
# ## 3. A calibration run
#
# `calibrate` builds the basis responses of the linear time-varying model (`phase =
# "nominal"`): one per load unit and per profile-error term, for fixed draws of errors
# (common random numbers). Gains, error scales and torques then cost no new solves; only the
# damping does. The loss is the mean squared log-RMS residual over (operating point,
# channel). `method="profile"` solves the cheap parameters for each damping value and
# optimises the damping on the profiled loss.

# %%
cfg = CalibrationConfig(preset="phm09_helical", free=("damping", "error_scale", "gain"), channels=("input", "output"),
                        grade=7, source="bgu", fs_hz=40_000.0,
                        duration_s=0.02 if FAST else 0.04, settle_s=0.02 if FAST else 0.04,
                        draws=1 if FAST else 2, seed=0, torques=torques, method="profile",
                        max_iter=1 if FAST else 15, progress=False)
df_fit = df[df.nominal_speed_hz.isin([30, 50])] if FAST else df      # fast: two of the three speeds
t1 = time.perf_counter()
res = calibrate(df_fit, cfg)
print(f"calibration: {time.perf_counter() - t1:.1f} s, {res.iterations} iterations, {res.n_solves} solves, "
      f"loss {res.loss:.4g}, converged {res.converged}")
for n in res.names:
    print(f"  {n:14s} {res.values[n]:.4g} +- {res.std_errors.get(n, float('nan')):.2g}")
print("metrics:", {k: round(v, 3) if isinstance(v, float) else v for k, v in res.metrics.items()})
print(res.residuals.to_string(index=False))
assert np.isfinite(res.loss)
assert res.loss_history and res.loss <= res.loss_history[0] * (1 + 1e-9)

fig, ax = plt.subplots(figsize=(5, 4), constrained_layout=True)
ax.plot(res.loss_history, "o-")
ax.set(xlabel="iteration", ylabel="loss (mean squared log residual)", yscale="log", title="calibration loss")
save(fig, "calibration_loss")
plt.show()

# %% [markdown]
# ## 4. The shipped fit
#
# `gearjax/data/phm09_fit.json` holds the converged fit (and, when made with the
# leave-one-speed-out check, its out-of-sample errors).

# %%
fit_path = DATA / "phm09_fit.json"
if not fit_path.is_file():
    print(f"{fit_path} not found: run `python scripts/calibrate_phm09.py` to make it; showing the run above")
    points = res.residuals
    fit = None
else:
    fit = json.loads(fit_path.read_text())
    print({k: fit[k] for k in ("preset", "damping", "error_scales", "gain", "torque_nm_per_label", "loss",
                               "iterations", "converged") if k in fit})
    points = pd.DataFrame(fit["points"])
    if "loso" in fit or "leave_one_speed_out" in fit:
        lo = fit.get("loso", fit.get("leave_one_speed_out"))
        lo = pd.DataFrame(lo["rows"] if isinstance(lo, dict) else lo)
        print("leave-one-speed-out:\n", lo.to_string(index=False))

fig, ax = plt.subplots(figsize=(5.5, 5), constrained_layout=True)
for (ch, lab), g in points.groupby(["channel", "load_label"]):
    ax.loglog(g.measured_rms_g, g.fitted_rms_g, "o", label=f"{ch}, {lab}")
lim = [points[["measured_rms_g", "fitted_rms_g"]].min().min() * 0.7, points[["measured_rms_g", "fitted_rms_g"]].max().max() * 1.4]
ax.plot(lim, lim, "k:", lw=1)
ax.set(xlabel="measured RMS [g]", ylabel="model RMS [g]",
       title="PHM09: model vs measured" + (" (shipped fit)" if fit is not None else " (this run)"))
ax.legend(fontsize="small")
save(fig, "calibration_fit")
plt.show()
err = np.abs(np.log(points.fitted_rms_g / points.measured_rms_g))
print(f"mean |log error| {err.mean():.3f} (x{np.exp(err.mean()):.2f}), max x{np.exp(err.max()):.2f}")
print(f"notebook time {time.time() - T0:.1f} s")

# %% [markdown]
# **Reading.** With damping, one error scale and two gains, the model reproduces the
# measured levels of both channels across speeds and loads to the factor printed above. The
# gains absorb the transmission path and sensor mounting that the model does not have (the
# paper's caveat: "not necessarily even the same scale"), so the fit constrains the *trends*
# (speed and load dependence), as the paper's Fig. 17 comparison does qualitatively. The
# Gauss–Newton standard errors and condition number flag parameter combinations the RMS
# data cannot separate (e.g. a gain against the error scale when the errors dominate).
