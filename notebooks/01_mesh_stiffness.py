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
# # 01 — Gear mesh stiffness of a helical pair (paper Secs. 2.3–2.5, 3.2)
#
# This tutorial rebuilds the mesh-stiffness figures of Cohen et al. (2024) with `gearjax`:
#
# 1. **Fig. 7** — the contribution of every slice `k_n` to the stiffness of *one* tooth pair,
#    from engagement to separation (the multi-slice method, Table 1 masks);
# 2. **Fig. 8** — the total GMS of the KHK pair built from shifted single-pair curves, with
#    the four "events" of Sec. 2.5;
# 3. spur vs helical, and the two integration modes (`"paper"` ceil masks vs `"smooth"`
#    exact integral);
# 4. **Fig. 14** — the convergence test: GMS error vs slice width, and time vs slices per mm.
#
# Set `GEARJAX_FAST=1` for the small CI version (fewer slice widths). Set
# `GEARJAX_FIG_DIR=<dir>` to save every figure as PNG (used by `studies/reproduce_paper.py`).

# %%
import time

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import gearjax  # noqa: F401  (enables float64)
from gearjax.mesh.excitation import paper_slices, table_for
from gearjax.presets import get_preset
from gearjax.mesh.stiffness import GMSOptions, PaperGMS, mesh_stiffness, n_slices_for, single_pair_stiffness

from gearjax.notebook import FAST, save  # noqa: E402  (GEARJAX_FAST, GEARJAX_FIG_DIR)


T0 = time.time()
print("fast mode:", FAST)

# %% [markdown]
# ## The KHK pair
#
# The paper's Table 2 is missing from our copy of the text; the `khk` preset is a
# **reconstruction** (m_n 2 mm, 20:40 teeth, beta 21.5 deg, W 20 mm) that gives the stated
# total contact ratio of about 2.65.

# %%
cfg = get_preset("khk")
pair = cfg.to_runtime()
eps_a, eps_b = float(pair.eps_alpha), float(pair.eps_beta)
eps_g = eps_a + eps_b
W_mm = cfg.face_width_mm
W_max_mm = W_mm * eps_a / eps_b
print(f"eps_alpha = {eps_a:.3f}, eps_beta = {eps_b:.3f}, eps_gamma = {eps_g:.3f}")
print(f"W = {W_mm:.1f} mm, W_max = W eps_alpha/eps_beta = {W_max_mm:.2f} mm  (W_max/W = {W_max_mm / W_mm:.3f})")
assert abs(eps_g - 2.65) < 0.02

# The slice stiffness per unit width k'(lam) along the path of contact (lam = 0: initial
# contact point of the pinion, lam = 1: pinion tip). Computed once, shared by everything below.
table = table_for(pair, GMSOptions())
lam = np.linspace(0, 1, 200)
kp = np.asarray(table.value(jnp.asarray(lam)))
print(f"k'(lam): {kp.min() / 1e9:.2f} .. {kp.max() / 1e9:.2f} N/(mm um)")

# %% [markdown]
# ## Fig. 7 — contribution of each slice over one pair's contact
#
# `"paper"` mode with a deliberately coarse slice width (500 um, 40 slices) so the slices
# are visible. `paper_slices` returns, for every position of the pair's leading slice,
# each slice's path position `lam_n` and its stiffness `k_n = W_slice k'(lam_n)` (the
# Table-1 masks of `single_pair_stiffness`; their sum is that function's value).
#
# The x axis is time in mesh periods since engagement (`tau = lam_lead * eps_alpha`),
# running to `eps_gamma`; the y axis is the slice index (axial position from the leading
# face end).

# %%
opt_coarse = GMSOptions(method=PaperGMS(slice_width_um=500.0))
n_coarse = n_slices_for(cfg, opt_coarse)
r = eps_b / eps_a
lam_lead = jnp.linspace(0.0, 1.0 + r, 600)
lam_n, k_n = paper_slices(pair, table, lam_lead, opt_coarse, n_coarse)
k_n = np.asarray(k_n)
k_pair = np.asarray(single_pair_stiffness(pair, table, lam_lead, opt_coarse, n_coarse))
assert np.allclose(k_n.sum(-1), k_pair, rtol=1e-12, atol=1.0)
tau_pair = np.asarray(lam_lead) * eps_a

fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True, constrained_layout=True,
                         gridspec_kw=dict(height_ratios=(2, 1)))
data = np.ma.masked_where(k_n.T <= 0, k_n.T / 1e6)
im = axes[0].pcolormesh(tau_pair, np.arange(1, n_coarse + 1), data, shading="nearest", cmap="jet")
fig.colorbar(im, ax=axes[0], label="slice stiffness $k_n$ [N/um]")
axes[0].set_ylabel("slice n (from leading face end)")
axes[0].set_title(f"Fig. 7: slice contributions, single pair (slice width {opt_coarse.slice_width_um:g} um)")
axes[1].plot(tau_pair, k_pair / 1e6, "k")
axes[1].set_xlabel("time since engagement [mesh periods]")
axes[1].set_ylabel("$k_e$ [N/um]")
for ax in axes:
    for x, c in ((eps_b, "tab:orange"), (eps_a, "tab:green")):
        ax.axvline(x, color=c, ls="--", lw=1)
save(fig, "fig07_slice_colormap")
plt.show()
print(f"growth phase: 0 .. {min(eps_a, eps_b):.3f} mesh periods; 'constant' phase: {min(eps_a, eps_b):.3f} .. "
      f"{max(eps_a, eps_b):.3f}; shrinkage: {max(eps_a, eps_b):.3f} .. {eps_g:.3f}")

# %% [markdown]
# The three phases of Sec. 2.1 are visible: slices join one by one (growth), a band of
# contact sweeps across the face (constant phase), slices leave one by one (shrinkage).
#
# **Difference from the paper.** With `W_max = (X_tip - X_ICP) cot(beta)` (Eq. 3) read on
# the base plane, the contact line of our pair can span `W_max = W eps_alpha/eps_beta`,
# which for `khk` is **larger than the face width** (`W_max/W = 1.27`). So the growth phase
# ends when the contact line reaches the *trailing face end* (after `eps_beta` mesh
# periods), not when the leading slice reaches the tip; in the "constant" phase the line
# covers the *whole face width* and moves up the profile (not a constant-length segment
# moving across the face as drawn in the paper); shrinkage starts when the leading end
# reaches the tip (after `eps_alpha` periods). This is the only reading in which the
# durations add up to the `eps_gamma` used in Eq. 12. The paper's Fig. 7 shows the
# other ordering (`W_max < W`).

# %% [markdown]
# ## Fig. 8 — from a single pair to the total GMS; the four events of Sec. 2.5
#
# The total GMS over one mesh period is the sum of the single-pair curve shifted by whole
# mesh periods (Eqs. 12–13); `ceil(eps_gamma) = 3` pairs can be in contact. We use the
# converged `"paper"` mode (15 um slices).

# %%
opt15 = GMSOptions(method=PaperGMS(slice_width_um=15.0))
n15 = n_slices_for(cfg, opt15)
pair_fn = jax.jit(lambda p, t, lam: single_pair_stiffness(p, t, lam, opt15, n15))
tau_s = np.linspace(0.0, eps_g, 800)
ke = np.asarray(pair_fn(pair, table, jnp.asarray(tau_s / eps_a)))

tau_c = np.linspace(0.0, 1.0, 400, endpoint=False)
shifted = np.stack([np.asarray(pair_fn(pair, table, jnp.asarray((tau_c + j) / eps_a))) for j in range(3)])
gms = shifted.sum(0)

g_end = min(eps_a, eps_b)        # end of growth (mesh periods since engagement)
c_end = max(eps_a, eps_b)        # end of the 'constant' phase
# a phase boundary b of a pair falls inside [0, 1) at frac(b), for pair p-floor(b)
events = {}
for b, what in ((g_end, "ends growth"), (c_end, "starts shrinking"), (eps_g, "separates")):
    j = int(np.floor(b))
    events[f"pair p-{j} {what}" if j else f"pair p {what}"] = b - j
for k_, v in sorted(events.items(), key=lambda kv: kv[1]):
    print(f"{k_:28s} at tau = {v:.3f} mesh periods")


def phase(t):
    if t < 0 or t >= eps_g:
        return "-"
    return "growth" if t < g_end else ("constant" if t < c_end else "shrinkage")


marks = sorted([0.0] + [v for v in events.values() if 0 < v < 1] + [1.0])
print("\ninterval (mesh periods)   pair p      pair p-1    pair p-2    GMS trend")
for a, b in zip(marks[:-1], marks[1:]):
    m = 0.5 * (a + b)
    ia, ib = int(a * len(tau_c)), max(int(b * len(tau_c)) - 1, int(a * len(tau_c)) + 1)
    trend = "rises" if gms[ib] > gms[ia] else "falls"
    print(f"[{a:.3f}, {b:.3f})          {phase(m):11s} {phase(m + 1):11s} {phase(m + 2):11s} {trend} "
          f"{100 * (gms[ib] - gms[ia]) / gms.mean():+.1f} %")

fig, axes = plt.subplots(1, 3, figsize=(14, 4), constrained_layout=True)
axes[0].plot(tau_s, ke / 1e6, "k")
axes[0].set(xlabel="time since engagement [mesh periods]", ylabel="$k_e$ [N/um]", title="(a) single pair")
cols = ["tab:blue", "tab:orange", "tab:green"]
for j in range(3):
    axes[1].plot(tau_c, shifted[j] / 1e6, color=cols[j], label=f"pair p-{j}" if j else "pair p")
axes[1].set(xlabel="mesh cycle [mesh periods]", ylabel="[N/um]", title="(b) pairs in one mesh period")
axes[1].legend(fontsize="small")
axes[2].plot(tau_c, gms / 1e6, "k")
axes[2].set(xlabel="mesh cycle [mesh periods]", ylabel="GMS [N/um]", title="(c) total GMS, one mesh period")
ev_cols = ["tab:green", "gold", "tab:blue"]
for ax in axes[1:]:
    for (k_, v), c in zip(events.items(), ev_cols):
        if 0 < v < 1:
            ax.axvline(v, color=c, ls="--", lw=1, label=k_ if ax is axes[2] else None)
    ax.axvline(0.0, color="tab:red", ls="--", lw=1, label="pair p engages" if ax is axes[2] else None)
axes[2].legend(fontsize="x-small")
save(fig, "fig08_gms_events")
plt.show()

# %% [markdown]
# **What our reconstruction shows.** The paper describes (for its `eps ~ 2.65` pair):
# Event 1 three pairs (growth / constant / shrinkage) until `p-2` separates (blue),
# Event 2 two pairs with a monotonic rise until `p-1` starts shrinking (yellow), Event 3
# growth against shrinkage until `p` starts its constant phase (green), Event 4 a monotonic
# fall until the next engagement (red). The table printed above gives our sequence.
# Because `W_max > W` for `khk`, the growth phase lasts `eps_beta = 1.17` mesh periods,
# *longer than one mesh period*: the new pair `p` is in growth during the whole period and
# the "p ends growth" event of the paper belongs to the previous pair (`p-1`, at 0.17).
# Our four intervals are
# (0–0.17) growth / growth / shrinkage: the GMS **rises** (about +7 %), two pairs add slices
# while one loses them; (0.17–0.48) growth / constant / shrinkage — the paper's Event 1:
# **nearly flat** (+0.3 %), a slice attaches for every slice that detaches; (0.48–0.65)
# growth / shrinkage / shrinkage: the GMS **falls** (about −8 %); (0.65–1) growth /
# shrinkage, two pairs only: again **nearly flat**. So the GMS is a smoothed square wave
# (high plateau, low plateau), not the rise–trade-off–fall sequence of the paper. Our
# "constant" phase is the one in which the contact line
# covers the full face and *moves up the profile*, so its stiffness follows `k'(lam)`
# averaged over the face rather than being constant. The order and the composition of the
# events therefore differ from the paper's description; the mechanism is the same: the GMS
# follows the **total contact-line length**, which varies by only a few percent because a
# slice attaches wherever another detaches, plus the profile dependence of `k'`.

# %%
ripple = (gms.max() - gms.min()) / gms.mean()
print(f"total GMS: mean {gms.mean() / 1e6:.1f} N/um = {gms.mean() / 1e6 / W_mm:.1f} N/(mm um) per face width, "
      f"peak-to-peak ripple {100 * ripple:.1f} % of the mean")
assert 5.0 < gms.mean() / 1e6 / W_mm < 40.0          # ISO 6336-1 c_gamma ~ 20 N/(mm um)
assert ripple < 0.15

# %% [markdown]
# ## Spur vs helical; "paper" vs "smooth"
#
# The same pair with the helix angle set to zero gives the classic spur curve: steps
# between single and double tooth contact (`eps_alpha` of the spur version is a little
# larger, 1.56, because the transverse pressure angle changes). The helical GMS is much
# smoother (Fig. 1 / Fig. 8 of the paper). `"smooth"` mode replaces the ceil-index slice
# sum by the exact integral over the loaded interval; it is the limit of `"paper"` mode as
# the slice width goes to 0 and is differentiable in helix angle and face width.

# %%
cfg_spur = get_preset("khk", helix_angle_deg=0.0)
pair_spur = cfg_spur.to_runtime()
table_spur = table_for(pair_spur, GMSOptions())          # same shapes: no recompilation
tau_g = jnp.arange(512) / 512
smooth = GMSOptions()
gms_fn = {}


def gms_of(p, t, opt, n_sl=None):
    key = (opt.mode, opt.slice_width_um, n_sl)
    if key not in gms_fn:
        gms_fn[key] = jax.jit(lambda pp, tt, ta: mesh_stiffness(pp, tt, ta, opt, 4, n_sl))
    return np.asarray(gms_fn[key](p, t, tau_g))


k_spur = gms_of(pair_spur, table_spur, smooth)
k_smooth = gms_of(pair, table, smooth)
k_paper = gms_of(pair, table, opt15, n15)          # reused by the convergence test

fig, axes = plt.subplots(1, 2, figsize=(12, 4), constrained_layout=True)
axes[0].plot(np.asarray(tau_g), k_spur / 1e6, label=f"spur (beta = 0, eps_alpha = {float(pair_spur.eps_alpha):.2f})")
axes[0].plot(np.asarray(tau_g), k_smooth / 1e6, label=f"helical (beta = {cfg.helix_angle_deg} deg)")
axes[0].set(xlabel="mesh cycle [mesh periods]", ylabel="GMS [N/um]", title="spur vs helical")
axes[0].legend(fontsize="small")
axes[1].plot(np.asarray(tau_g), k_paper / 1e6, label="paper mode, 15 um slices")
axes[1].plot(np.asarray(tau_g), k_smooth / 1e6, "--", label="smooth mode (exact integral)")
axes[1].set(xlabel="mesh cycle [mesh periods]", ylabel="GMS [N/um]", title="paper vs smooth")
axes[1].legend(fontsize="small")
save(fig, "gms_spur_vs_helical")
plt.show()

rel = np.max(np.abs(k_paper - k_smooth)) / np.mean(k_smooth)
print(f"spur ripple {100 * (k_spur.max() - k_spur.min()) / k_spur.mean():.0f} %, helical "
      f"{100 * (k_smooth.max() - k_smooth.min()) / k_smooth.mean():.1f} %")
print(f"paper(15 um) vs smooth: max difference {100 * rel:.3f} % of the mean GMS")
assert rel < 0.01
assert (k_spur.max() - k_spur.min()) > 3 * (k_smooth.max() - k_smooth.min())

# %% [markdown]
# ## Fig. 14 — convergence test
#
# As in Sec. 3.2 the error of each slice width is measured against the **finest width
# tested** (10 um); we also show the error against the exact integral (`"smooth"`), which
# the paper did not have (fast mode: only 15, 250, 1000 um, reference 15 um). Error metric: the RMS difference over one mesh cycle, in % of
# the mean GMS. Time: one jitted GMS cycle (512 points, 4 pairs) after compilation, on
# this CPU. (The paper's Fig. 14 shows the vibration-signal error; the GMS error is what
# drives it, and the paper states the two behave the same.)

# %%
widths = [15.0, 250.0, 1000.0] if FAST else [10.0, 15.0, 25.0, 50.0, 100.0, 250.0, 500.0, 1000.0]
res = {}
for sw in widths:
    opt = GMSOptions(method=PaperGMS(slice_width_um=sw))
    n_sl = n_slices_for(cfg, opt)
    k = gms_of(pair, table, opt, n_sl)                   # compile + run
    f = gms_fn[(opt.mode, opt.slice_width_um, n_sl)]
    reps = 1 if FAST else 3
    t1 = time.perf_counter()
    for _ in range(reps):
        f(pair, table, tau_g).block_until_ready()
    res[sw] = (k, (time.perf_counter() - t1) / reps)

k_ref = res[min(widths)][0]
sw_arr = np.array(widths)
err_fin = np.array([100 * np.sqrt(np.mean((res[s][0] - k_ref) ** 2)) / k_ref.mean() for s in widths])
err_ex = np.array([100 * np.sqrt(np.mean((res[s][0] - k_smooth) ** 2)) / k_smooth.mean() for s in widths])
t_run = np.array([res[s][1] for s in widths])
print(" width [um]  slices/mm   err vs finest [%]  err vs exact [%]   time [ms]")
for s, a, b, t in zip(widths, err_fin, err_ex, t_run):
    print(f"{s:10.0f} {1000 / s:10.1f} {a:18.4f} {b:17.4f} {1e3 * t:11.2f}")

fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
axes[0].plot(1000 / sw_arr[1:], err_fin[1:], "o-", label=f"vs finest ({min(widths):g} um), as the paper")
axes[0].plot(1000 / sw_arr, err_ex, "s--", label="vs exact integral (smooth mode)")
axes[0].axhline(1.0, color="gray", ls=":", label="1 %")
axes[0].set(xscale="log", yscale="log", xlabel="slices per mm", ylabel="GMS error [% of mean]",
            title="(a) discretization error")
axes[0].legend(fontsize="small")
axes[1].plot(1000 / sw_arr, 1e3 * t_run, "o-")
axes[1].set(xscale="log", yscale="log", xlabel="slices per mm", ylabel="time per GMS cycle [ms]",
            title="(b) computation time")
save(fig, "fig14_convergence")
plt.show()

i15 = widths.index(15.0)
assert err_ex[i15] < 1.0, "15 um must be converged below 1 %"
assert err_ex[-1] > err_ex[i15]
print(f"15 um slices: error {err_ex[i15]:.3f} % vs exact (paper: < 1 % from about 15 um on)")
print(f"notebook time {time.time() - T0:.1f} s")

# %% [markdown]
# **Reading.** The error falls roughly in proportion to the slice width (a Riemann sum
# of a smooth integrand with ceil masks) and is far below 1 % at 15 um, as in the paper.
# Our errors are smaller than the paper's at coarse widths because our slice masks sample
# `k'` at the slice positions of Table 1 on a smooth tabulated `k'(lam)`; the qualitative
# shape (sharp drop, then a plateau near the reference) is the same. The time grows
# linearly with the number of slices (the masks are `n_points x n_pairs x n_slices` arrays);
# `"smooth"` mode costs the same as a single slice and has no discretization error.
