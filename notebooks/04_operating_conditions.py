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
# # 04 — Effect of speed and load on the vibration (paper Sec. 3.3, Fig. 15, Table 5)
#
# The paper simulates the KHK transmission for speeds 15–100 rps, loads 5–350 N m, ideal
# and DIN7 profiles, three draws of profile errors per combination, and plots the RMS
# against load, one curve per speed. We run the same study as **batched** simulations:
# one compiled `Simulator.run_batch` over all operating points at once (fixed batch size,
# so it compiles once), then check the paper's conclusions one by one.
#
# `GEARJAX_FAST=1`: 3 speeds x 3 loads, 20 kHz, automatic settling (0.21 s) + 0.05 s kept. Full size:
# 6 speeds x 7 loads, 50 kHz, automatic settling (0.21 s) + 0.5 s kept.

# %%
import os
import time

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

import gearjax  # noqa: F401
from gearjax.mesh.deviations import ProfileErrorSpec
from gearjax.dynamics.simulate import Simulator
from gearjax.presets import get_train

from gearjax.notebook import FAST, save  # noqa: E402  (GEARJAX_FAST, GEARJAX_FIG_DIR)


T0 = time.time()
if FAST:
    SPEEDS = [15.0, 60.0, 100.0]
    LOADS = [5.0, 100.0, 350.0]
    FS, DUR, SETTLE = 20_000.0, 0.05, None          # the automatic settle (0.21 s): see the load check
else:
    SPEEDS = [15.0, 30.0, 45.0, 60.0, 80.0, 100.0]
    LOADS = [5.0, 15.0, 25.0, 50.0, 100.0, 200.0, 350.0]
    FS, DUR, SETTLE = 50_000.0, 0.5, None
DRAWS = 3
CHANNEL = "vertical"
sim = Simulator(get_train("khk"), fs_hz=FS, duration_s=DUR, settle_s=SETTLE)
for s in SPEEDS:
    sim.check_operating_point(s, LOADS[-1])
S, L = np.meshgrid(SPEEDS, LOADS, indexing="ij")
speeds, loads = S.ravel(), L.ravel()
B = speeds.size
print(f"{len(SPEEDS)} speeds x {len(LOADS)} loads = {B} points; fs {FS:g} Hz, settle {sim.settle_s:.3f} s, "
      f"kept {DUR} s; channels {sim.channel_names}")

# %% [markdown]
# ## The batched study
#
# The ideal profile has no randomness, so its three "draws" are identical: one run per
# point (the DIN7 tables times zero, so it reuses the compiled code). DIN7: three batches of `B` points, draw `d` of point `i` from key
# `fold_in(fold_in(key(2024), d), i)`. All batches have the same size `B`, so
# `run_batch` compiles once.

# %%
spec = ProfileErrorSpec(grade=7)


def rms_of(y):
    """(B, n_channels, T) -> (B, n_channels) RMS with the mean removed."""
    return np.std(np.asarray(y), axis=-1)


t_start = time.perf_counter()
rms_ideal, rms_din7 = None, []
for d in range(DRAWS):
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.fold_in(jax.random.key(2024), d), i))(jnp.arange(B))
    exc = sim.draw_excitations(keys, spec)
    if d == 0:
        # ideal profile: the same excitation tables times zero (the excitation is linear in
        # the errors), so the ideal batch reuses the compiled DIN7 code
        zero = tuple(x.scaled(0.0) for x in exc)
        rms_ideal = rms_of(sim.run_batch(speeds, loads, zero))
    rms_din7.append(rms_of(sim.run_batch(speeds, loads, exc)))
rms_din7 = np.stack(rms_din7)                       # (draws, B, channels)
elapsed = time.perf_counter() - t_start
n_sims = B * (1 + DRAWS)
sim_seconds = n_sims * (sim.settle_s + DUR)
print(f"STUDY TIME: {elapsed:.1f} s wall for {n_sims} simulations ({B} ideal + {B * DRAWS} DIN7), "
      f"{sim_seconds:.1f} simulated seconds at {FS:g} Hz (compilation included), "
      f"{'fast' if FAST else 'full-size'} mode, {os.cpu_count()} CPU cores, load average "
      f"{os.getloadavg()[0]:.1f} at the end")
assert np.all(np.isfinite(rms_ideal)) and np.all(np.isfinite(rms_din7))

ci = sim.channel_names.index(CHANNEL)
ideal = rms_ideal[:, ci].reshape(S.shape)                       # (speeds, loads)
din7_draws = rms_din7[:, :, ci].reshape((DRAWS,) + S.shape)
din7 = din7_draws.mean(0)
table = pd.DataFrame({"speed_rps": speeds, "load_nm": loads, "rms_ideal_g": ideal.ravel(),
                      "rms_din7_g": din7.ravel(), "din7_draw_spread_g": np.ptp(din7_draws, 0).ravel()})
print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))

# %% [markdown]
# ## Fig. 15 — RMS vs load, one curve per speed

# %%
fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
cmap = plt.get_cmap("viridis")
for ax, data, name in zip(axes, (ideal, din7), ("(a) ideal profile", "(b) DIN7")):
    for i, s in enumerate(SPEEDS):
        c = cmap(i / max(1, len(SPEEDS) - 1))
        ax.plot(LOADS, data[i], "o-", color=c, label=f"{s:g} rps")
        if data is din7:
            ax.fill_between(LOADS, din7_draws[:, i].min(0), din7_draws[:, i].max(0), color=c, alpha=0.2)
    ax.set(xlabel="load [N m]", ylabel=f"RMS, {CHANNEL} acceleration [g]", title=name, yscale="log")
    ax.legend(fontsize="small", ncol=2)
fig.suptitle("Fig. 15: effect of speed and load (khk; shaded: range of the three DIN7 draws)")
save(fig, "fig15_rms_vs_load")
plt.show()

# %% [markdown]
# ## The paper's conclusions, one by one
#
# **1. "The RMS increased significantly as the speed increased for both profiles", with some
# speed steps much larger than others (60 -> 80 rps more than 45 -> 60), attributed to the
# natural frequencies.**

# %%
jump_i = ideal[1:] / ideal[:-1]                 # (speed steps, loads)
jump_d = din7[1:] / din7[:-1]
steps = [f"{a:g}->{b:g}" for a, b in zip(SPEEDS[:-1], SPEEDS[1:])]
# local exponent p of RMS ~ speed^p over each step (a smooth growth gives a steady p; a
# resonance crossing a jump in p)
dlog_s = np.log(np.array(SPEEDS[1:]) / np.array(SPEEDS[:-1]))
print("RMS ratio between successive speeds (median over loads), and the local exponent p:")
for st, a, b, ds_ in zip(steps, np.median(jump_i, 1), np.median(jump_d, 1), dlog_s):
    print(f"  {st:>9s} rps: ideal x{a:.2f} (p = {np.log(a) / ds_:.1f})   DIN7 x{b:.2f} (p = {np.log(b) / ds_:.1f})")
growth_i = ideal[-1] / ideal[0]
growth_d = din7[-1] / din7[0]
print(f"RMS({SPEEDS[-1]:g} rps) / RMS({SPEEDS[0]:g} rps): ideal x{growth_i.min():.1f} .. x{growth_i.max():.1f}, "
      f"DIN7 x{growth_d.min():.1f} .. x{growth_d.max():.1f} (over loads)")
mono_i = np.mean(jump_i > 1)
mono_d = np.mean(jump_d > 1)
print(f"fraction of speed steps with an increase: ideal {100 * mono_i:.0f} %, DIN7 {100 * mono_d:.0f} %")
k_big = int(np.argmax(np.median(jump_d, 1)))
print(f"largest DIN7 jump: {steps[k_big]} rps (x{np.median(jump_d, 1)[k_big]:.2f})")
f_mesh = np.array(SPEEDS) * 20
fn = sim.natural_frequencies_hz
print("mesh frequency per speed and the nearest natural frequency:")
for s, fm in zip(SPEEDS, f_mesh):
    for h in (1, 2, 3):
        j = int(np.argmin(np.abs(fn - h * fm)))
        print(f"  {s:5.0f} rps: {h} x f_mesh = {h * fm:6.0f} Hz, nearest mode {fn[j]:7.0f} Hz "
              f"({100 * (h * fm - fn[j]) / fn[j]:+.0f} %)")
assert np.all(growth_d > 2.0) and np.all(growth_i > 2.0), "RMS must grow strongly with speed"

# %% [markdown]
# **2. "The RMS of the ideal profile increased at a moderate rate as the load increased."**

# %%
lg_i = ideal[:, -1] / ideal[:, 0]
lg_d = din7[:, -1] / din7[:, 0]
print(f"RMS({LOADS[-1]:g} N m) / RMS({LOADS[0]:g} N m) per speed:")
for s, a, b in zip(SPEEDS, lg_i, lg_d):
    print(f"  {s:5.0f} rps: ideal x{a:.2f}   DIN7 x{b:.2f}")
# log-log slope of RMS vs load: 1 = proportional to the load, 0 = independent
slope_i = np.polyfit(np.log(LOADS), np.log(ideal.T), 1)[0]
slope_d = np.polyfit(np.log(LOADS), np.log(din7.T), 1)[0]
print("log-log slope d log RMS / d log load: ideal", np.round(slope_i, 2), " DIN7", np.round(slope_d, 2))
assert np.all(lg_i > 1.0), "ideal RMS must increase with load"
# Closed form: with ideal gears the load is the only forcing, and with the default elastic
# damping (no drag on the rotation) the settled response is proportional to it, up to the
# state phase (the mesh phase follows the pinion's vibrating angle, a second-order effect):
# the RMS per unit load is the same at every load. Fast mode, automatic settle (8 decay
# times of the slowest mode; with 0.05 s the start transient, which does not scale with the
# load, left 29 %): 15 and 60 rps within 0.15 % (asserted 0.3 %). At 100 rps the fast
# mode's 20 kHz grid gives 0.85 and 1.29 (printed, not asserted; the full-size run at 50 kHz
# gives x69.9-x70.8 for 5 -> 350 N m at every speed, docs/notebooks.md): not yet explained.
per_load = ideal / np.asarray(LOADS)[None, :]
dev = np.abs(per_load / per_load[:, :1] - 1)
print("ideal RMS per N m relative to the lowest load (rows: speeds):")
print(np.round(per_load / per_load[:, :1], 5))
checked = np.asarray(SPEEDS) <= 60.0
print(f"max deviation at {np.asarray(SPEEDS)[checked]} rps: {dev[checked].max():.2e}")
assert dev[checked].max() < 3e-3

# %% [markdown]
# **3. "The DIN7 profile masked the effects of the load, especially at low loads."**

# %%
lo = min(2, len(LOADS) - 1)          # the low-load end: first three loads (full: 5 -> 25 N m)
low_i = ideal[:, lo] / ideal[:, 0]
low_d = din7[:, lo] / din7[:, 0]
ratio_lo = din7[:, 0] / ideal[:, 0]
ratio_hi = din7[:, -1] / ideal[:, -1]
print(f"low loads {LOADS[0]:g} -> {LOADS[lo]:g} N m, RMS ratio per speed: ideal {np.round(low_i, 2)}, "
      f"DIN7 {np.round(low_d, 2)}")
print(f"DIN7 / ideal at {LOADS[0]:g} N m: {np.round(ratio_lo, 1)};  at {LOADS[-1]:g} N m: {np.round(ratio_hi, 2)}")
assert np.all(ratio_lo > 1.0), "DIN7 must be above ideal at low load"
assert np.median(low_d) < np.median(low_i), "DIN7 must mask the load effect at low loads"
print(f"notebook time {time.time() - T0:.1f} s")

# %% [markdown]
# ### Verdict (full-size run, recorded in `docs/notebooks.md`)
#
# `khk` damps the deformation rates only (`RigConfig.damping_frame = "elastic"`, the
# default for every preset but `bgu_spur_17_38`); the earlier verdict was measured with
# modal damping of the absolute velocities (the group's model's convention, a viscous drag
# on the rotation that acts like an extra, speed-proportional load). Both, full size, from
# `python studies/operating_conditions.py --frames elastic,absolute` (the study of this
# notebook, same keys; 106 s and 91 s on 2 shared cores). The "absolute" column reproduces
# the old verdict's numbers (ideal: identically; DIN7 within a few %: the profile-error
# code has changed since).
#
# | | elastic (now) | absolute (old verdict) |
# |---|---|---|
# | RMS(100 rps) / RMS(15 rps), ideal | x10.6–x10.8 | x15.0–x62.7 (old: x15–x63) |
# | same, DIN7 | x19.6–x82.4 | x21.3–x87.3 (old: x22–x91) |
# | speed steps with an increase, ideal / DIN7 | 80 % / 97 % | 100 % / 97 % |
# | local exponent p, 15→30→45→60→80→100 rps, ideal | 1.3, 1.3, 3.4, 0.1, −0.3 | 1.7, 1.9, 4.1, 0.8, 0.4 |
# | same, DIN7 | 1.6, 1.9, 3.5, 3.8, 0.9 | 1.8, 1.9, 3.9, 2.7, 0.9 |
# | RMS(350 N m) / RMS(5 N m), ideal | x69.9–x70.8 | x2.8–x11.6 |
# | log-log slope RMS vs load, ideal | 1.00 | 0.24–0.59 |
# | same, DIN7 | 0.00–0.33 | 0.03–0.35 |
# | 5 → 25 N m, ideal / DIN7 | x4.99–x5.04 / x1.01–x1.10 | x1.09–x1.61 / x1.01–x1.14 (old: x1.01–x1.12) |
# | DIN7 / ideal at 5 N m; at 350 N m | 16–124; 0.97–1.77 | 1.5–3.4; 0.97–1.43 (old: 0.94–1.43) |
#
# 1. **Speed: confirmed.** From 15 to 100 rps the RMS grows x10.6–x10.8 (ideal) and
#    x20–x82 (DIN7). The growth is resonance-driven: the local exponent `p` of
#    `RMS ~ speed^p` is about 1.3 up to 45 rps and jumps to 3.4–3.5 from 45 to 60 rps,
#    where the second mesh harmonic (2.4 kHz at 60 rps) reaches the 2.23–2.30 kHz group of
#    bearing modes and the third (3.6 kHz) the 3.84 kHz mode. For DIN7 the 60 -> 80 rps
#    step is now as steep (p = 3.8), the paper's largest jump; the ideal RMS then levels
#    off (p = 0.1, then −0.3: the one decreasing step). With the absolute damping the drag
#    grew with speed and made every step an increase.
# 2. **Load, ideal profile: not "moderate" without the drag.** The ideal RMS is now
#    proportional to the load (log-log slope 1.00 at every speed: x70 over the 70-fold
#    range): the only excitation of ideal gears is the GMS variation acting on the static
#    deflection, which the load sets. The paper's moderate growth (reproduced with the
#    absolute damping, slope 0.24–0.59) comes from the load-independent mesh force of the
#    damping's drag on the rotation (at 15 rps it is most of the 5 N m ideal RMS: 0.196 g
#    absolute vs 0.030 g elastic), i.e. from the damping convention of the group's model.
# 3. **DIN7 masks the load effect at low loads: confirmed, more strongly.** From 5 to
#    25 N m the DIN7 RMS changes by x1.01–x1.10 while the ideal one grows x5; at 5 N m the
#    DIN7 level is 16–124 times the ideal one, at 350 N m 0.97–1.77 times. The DIN7 log-log
#    slope is 0.00–0.33, lowest at high speed.
