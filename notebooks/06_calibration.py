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
# # 06 — Calibrating the model to the PHM09 gearbox: bounded, load-aware, cross-validated
#
# The paper validates the model qualitatively (spectra and RMS trends, Sec. 3.4). With a
# differentiable simulator we can *fit* the uncertain parameters to measured vibration.
# Data: the healthy PHM 2009 helical gearbox ("helical 1"), summarised in
# `gearjax/data/phm09_measured.csv` (RMS and order amplitudes per record and channel).
# Model: `phm09_helical` (the gearbox's published teeth, 16:48 then 24:40; the dimensions
# are not published and are part of the fit).
#
# Steps: (1) the measured table; (2) the loads, and why one torque must be given; (3) the
# geometry, by a profile scan; (4) a calibration run (`gearjax.calibrate`, `method="profile"`);
# (5) the shipped fit `gearjax/data/phm09_fit.json` (made by `studies/calibrate_phm09.py`):
# fitted RMS, load ratios, order amplitudes, identifiability and leave-one-speed-out.
#
# `GEARJAX_FAST=1`: a two-point scan and a 1-iteration fit on short signals at two of the
# three speeds (the mechanics, not a converged fit); full: the scan and fit of the script
# without its leave-one-speed-out refits.

# %%
import json
import time
from pathlib import Path

import matplotlib.pyplot as plt
import jax.numpy as jnp
import numpy as np
import pandas as pd

import gearjax
from gearjax.calibrate import CalibrationConfig, CalibrationProblem, calibrate
from gearjax.calibrate.scan import geometry_grid, scan_geometry
from gearjax.data.phm09 import measured_table
from gearjax.plots.signals import plot_rms_vs_speed

from gearjax.notebook import FAST, save  # noqa: E402  (GEARJAX_FAST, GEARJAX_FIG_DIR)


T0 = time.time()
DATA = Path(gearjax.__file__).parent / "data"

# %% [markdown]
# ## 1. The measured table
#
# One row per record and accelerometer channel: AC RMS in g of the raw 4 s record, and
# order amplitudes (g, 0-peak) at input-shaft orders: 8 is the stage-2 mesh (24 teeth at
# 1/3 of the input speed), 16 the stage-1 mesh; 7/9 and 15/17 their first sidebands.

# %%
df = measured_table()
print(df[["run", "nominal_speed_hz", "load_label", "channel", "rms_g", "amp_o8", "amp_o16"]].to_string(index=False))
fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
for ax, ch in zip(axes, ("input", "output")):
    plot_rms_vs_speed(df, ax=ax, channel=ch)
save(fig, "phm09_measured_rms")
plt.show()

# %% [markdown]
# ## 2. Loads
#
# The PHM09 loads are labels ("High", "Low"), not torques. The label "Low" runs slower
# (more motor slip) and louder: it is the heavier load (the labels look swapped). The model
# is linear in (load, profile-error scale) in `phase="nominal"`, and its damping acts on the
# deformations only (`damping_frame="elastic"`: no drag without load), so scaling both
# torques and the error scale by c and the gains by 1/c changes no prediction: one torque
# has to be *given*. We hold the heavy label at 100 N m at the output (an assumption) and
# fit the light one; the data then fix every other level relative to it.

# %%
T_HEAVY = 100.0
torques = {"Low": T_HEAVY, "High": 0.15 * T_HEAVY}          # High: the start of its fit
ORDERS = (7.0, 8.0, 9.0, 15.0, 16.0, 17.0)
BOUNDS = {"damping": (0.01, 0.1), "error_scale": (0.33, 2.0), "gain": (0.1, 10.0), "noise": (1e-3, 0.3),
          "torque": (0.5, T_HEAVY), "path_hz": (200.0, 10_000.0), "path_zeta": (0.01, 0.3), "path_gain": (0.01, 10.0)}

# %% [markdown]
# ## The transmission path
#
# The model's channels are wheel-centre accelerations; the accelerometers sit on the
# housing. Free group `path`: one resonance per channel (the housing mode that carries the
# vibration to the sensor), H_c(f) = 1 + g w_c^2 / (w_c^2 - w^2 + 2 i zeta w_c w), applied
# to the record before the gain (`gearjax.chain.MeasurementChain`'s parametric path). It
# costs no solves: the basis statistics are spectra, and the path only re-weights them. Its
# frequency is multimodal, so the scan starts it from several values (`starts=`).

# %% [markdown]
# ## 3. Geometry by a profile scan
#
# Module and helix angle (shared by both stages: 16 + 48 = 24 + 40 teeth, so the stages
# then have one centre distance) change the GMS, the mesh vectors, the masses and the
# profile-error quadrature: the loss is nonlinear and, through the sampled tables,
# piecewise smooth in them. `scan_geometry` rebuilds the problem at each grid point on
# one compiled program and minimises the loss over the parameters that cost no solves
# (gains, error scale, torque, noise floors) at fixed damping: a profile likelihood.

# %%
cfg = CalibrationConfig(preset="phm09_helical", free=("damping", "error_scale", "gain", "torque", "noise", "path"),
                        channels=("input", "output"), grade=7, source="bgu", fs_hz=40_000.0,
                        duration_s=0.02 if FAST else 0.1, settle_s=0.02 if FAST else 0.04,
                        oversample=1 if FAST else 2, draws=1 if FAST else 2, seed=0, torques=torques,
                        hold_torques=("Low",), bounds=BOUNDS,
                        start={"damping": 0.05, "gain": 1.0, "noise": 0.05, "path_hz": 900.0, "path_zeta": 0.05,
                               "path_gain": 1.0},
                        orders=ORDERS, order_weight=(0.0, 0.0, 0.0, 0.03, 0.03, 0.03), method="profile",
                        max_iter=1 if FAST else 15,
                        progress=False)
df_fit = df[df.nominal_speed_hz.isin([30, 50])] if FAST else df      # fast: two of the three speeds
grid = (geometry_grid(module_mm=(2.0, 2.5), helix_angle_deg=(20.0,)) if FAST else
        geometry_grid(module_mm=(1.75, 2.0, 2.5, 3.0), helix_angle_deg=(10.0, 15.0, 20.0, 25.0, 30.0)))
t1 = time.perf_counter()
prob = CalibrationProblem(df_fit, cfg)
starts = [{"path_hz_input": f, "path_hz_output": f} for f in ((900.0,) if FAST else (400.0, 900.0, 2000.0, 4500.0))]
scan, best, u_best = scan_geometry(prob, grid, starts=starts)
print(f"geometry scan: {len(grid)} points, {time.perf_counter() - t1:.1f} s")
print(scan[["module_mm", "helix_angle_deg", "loss", "rms_loss"]].to_string(index=False))
assert np.all(np.isfinite(scan["loss"])) and best.config.geometry == grid[int(scan["loss"].idxmin())]

# %% [markdown]
# ## 4. A calibration run at the best geometry
#
# `calibrate` builds the basis responses of the linear time-varying model (one per load
# unit and per profile-error term, for fixed draws: common random numbers). Gains, error
# scales, torques and noise floors cost no new solves; the damping does. The loss is the
# mean squared log-RMS residual plus `order_weight` x the mean squared log order-amplitude
# residual. `method="profile"` solves the cheap parameters for each damping value and runs
# BFGS on the profiled loss (its gradient by a VJP through the solver).

# %%
t1 = time.perf_counter()
res = calibrate(None, problem=best, u0=u_best)
print(f"calibration: {time.perf_counter() - t1:.1f} s, {res.iterations} iterations, {res.n_solves} solves, "
      f"loss {res.loss:.4g}, converged {res.converged}")
for n in res.names:
    print(f"  {n:14s} {res.values[n]:.4g} +- {res.std_errors.get(n, float('nan')):.2g}")
print(res.residuals.to_string(index=False))
assert np.isfinite(res.loss) and res.loss <= res.loss_history[0] * (1 + 1e-9)

# The noise floor adds in power (gearjax.calibrate.parameters: measured^2 = (gain x
# simulated)^2 + noise^2): raising both channels' floors by 0.05 g at the scan's best values must
# raise every predicted mean square by exactly the difference of the floors' squares.
st_fit = best.gram(u_best)
x_fit = np.asarray(best.to_x(u_best), dtype=float)
x_up = x_fit.copy()
for i, n in enumerate(best.names):
    if n.startswith("noise_"):
        x_up[i] += 0.05
ms = [np.exp(2 * np.asarray(best.objective.predictions_x(jnp.asarray(x), st_fit)[0])) for x in (x_fit, x_up)]
want = np.array([x_up[best.names.index(f"noise_{c}")] ** 2 - x_fit[best.names.index(f"noise_{c}")] ** 2
                 for c in best.channels])
noise_err = np.max(np.abs((ms[1] - ms[0]) / want[None, :] - 1))
print(f"noise floor in power: max relative error {noise_err:.1e}")
assert noise_err < 1e-6                     # exact up to round-off (1e-12 here)

fig, ax = plt.subplots(figsize=(5, 4), constrained_layout=True)
ax.plot(res.loss_history, "o-")
ax.set(xlabel="iteration", ylabel="loss", yscale="log", title="calibration loss (this run)")
save(fig, "calibration_loss")
plt.show()

# %% [markdown]
# ## 5. The shipped fit
#
# `gearjax/data/phm09_fit.json`: the script's fit of all three speeds, both labels and
# channels, with its geometry scan, load ratios, order amplitudes, the Gauss-Newton
# identifiability and the leave-one-speed-out refits (each held-out speed predicted by a
# fit, geometry scan included, of the other two).

# %%
fit = json.loads((DATA / "phm09_fit.json").read_text())
print({k: fit.get(k) for k in ("geometry", "damping", "error_scales", "gain", "noise_g", "torque_nm_per_label",
                               "path", "on_bound", "loss", "iterations", "converged")})
points = pd.DataFrame(fit["points"])
points["rel_error"] = points.fitted_rms_g / points.measured_rms_g - 1
print(points[["speed_rps", "load_label", "channel", "measured_rms_g", "fitted_rms_g", "rel_error"]]
      .to_string(index=False))
ratios = pd.DataFrame(fit["load_ratios"])
print("heavy / light RMS ratio:\n", ratios.to_string(index=False))
if "leave_one_speed_out" in fit:
    lo = pd.DataFrame(fit["leave_one_speed_out"]["rows"])
    print("leave-one-speed-out:\n", lo[["left_out_speed_hz", "load_label", "channel", "measured_rms_g",
                                        "predicted_rms_g", "rel_error"]].to_string(index=False))
print("identifiability (eigenvalues of J^T J in log-parameters, largest first):")
for c in fit["identifiability"]["combinations"]:
    print(f"  {c['eigenvalue']:.3g}: {c['log_combination']}")

sc = pd.DataFrame(fit["geometry_scan"]).pivot(index="module_mm", columns="helix_angle_deg", values="loss")
fig, axes = plt.subplots(1, 3, figsize=(15, 4.5), constrained_layout=True)
im = axes[0].imshow(np.log10(sc.to_numpy()), origin="lower", aspect="auto", cmap="viridis")
axes[0].set(xticks=range(len(sc.columns)), xticklabels=[f"{v:g}" for v in sc.columns], yticks=range(len(sc.index)),
            yticklabels=[f"{v:g}" for v in sc.index], xlabel="helix angle [deg]", ylabel="normal module [mm]",
            title="profiled loss (log10) over geometry")
fig.colorbar(im, ax=axes[0])
for (ch, lab), g in points.groupby(["channel", "load_label"]):
    axes[1].loglog(g.measured_rms_g, g.fitted_rms_g, "o", label=f"{ch}, {lab}")
lim = [points[["measured_rms_g", "fitted_rms_g"]].min().min() * 0.8, points[["measured_rms_g", "fitted_rms_g"]].max().max() * 1.25]
axes[1].plot(lim, lim, "k:", lw=1)
axes[1].fill_between(lim, np.array(lim) * 0.9, np.array(lim) * 1.1, color="0.9")
axes[1].set(xlabel="measured RMS [g]", ylabel="model RMS [g]", title="fitted RMS (band: +-10 %)")
axes[1].legend(fontsize="small")
op = pd.DataFrame(fit["order_points"])
if len(op):
    for k, g in op.groupby("order"):
        axes[2].loglog(g.measured_g, g.fitted_g, "o", ms=4, label=f"order {k:g}")
    lo_, hi_ = op[["measured_g", "fitted_g"]].min().min() * 0.7, op[["measured_g", "fitted_g"]].max().max() * 1.4
    axes[2].plot([lo_, hi_], [lo_, hi_], "k:", lw=1)
    axes[2].set(xlabel="measured amplitude [g]", ylabel="model amplitude [g]", title="order amplitudes")
    axes[2].legend(fontsize="x-small", ncol=2)
save(fig, "calibration_fit")
plt.show()
print(f"fitted RMS: max |rel error| {points.rel_error.abs().max():.3f}; "
      f"load ratios: max |rel error| {ratios.rel_error.abs().max():.3f}")
print(f"notebook time {time.time() - T0:.1f} s")

# %% [markdown]
# **Reading.** See docs/calibration.md ("PHM09 fit") for the numbers of the shipped fit
# and what limits it. In short: with the damping acting on deformations only, the model
# sees the load, and with one transmission-path resonance per channel (the housing between
# the wheel centres and the accelerometers) the fitted RMS is within 5.7 % at every point
# and the heavy/light RMS ratios within 8.6 % of the measured. The leave-one-speed-out
# predictions of the light label are not that good (4 of 12 outside 15 %, worst -22 %): the
# folds split the light-load level differently between load, profile errors and noise floor, and choose
# different geometries. Where the fit sits on a bound (DIN grade, both paths' damping,
# the input path's gain) the data want a value
# outside the physical range: a sign of what the model lacks (a housing with its own modes,
# which would also carry the stage-2 mesh lines the model misses), not a value to trust.
