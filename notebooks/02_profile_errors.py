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
# # 02 — Profile errors and the mesh excitation (paper Sec. 2.6)
#
# 1. profile tolerances by quality grade, from the group's model (`"bgu"`, labelled DIN 3962
#    there) and from ISO 1328-1 (2013 and 1995 editions);
# 2. **Fig. 10** — the per-slice profile error of one pinion tooth and one gear tooth
#    while the pair passes through the mesh;
# 3. the resulting excitation force `sum_n k_n e_n` over a hunting period.
#
# `GEARJAX_FAST=1`: same content (it is cheap); `GEARJAX_FIG_DIR`: save the figures.

# %%
import time
from pathlib import Path

import jax
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

import gearjax  # noqa: F401
from gearjax.mesh.deviations import ProfileErrorSpec, draw_profile_errors, ideal_profile_errors
from gearjax.mesh.excitation import force_over_hunting_period, mesh_excitation, per_slice_error_map
from gearjax.presets import get_preset
from gearjax.mesh.tolerances import profile_tolerances
from gearjax.plots.signals import plot_order_spectrum

from gearjax.notebook import FAST, save  # noqa: E402  (GEARJAX_FAST, GEARJAX_FIG_DIR)


T0 = time.time()
cfg = get_preset("khk")
pair = cfg.to_runtime()
m_t = float(pair.m_t) * 1e3
d_p, d_g = m_t * cfg.teeth_pinion, m_t * cfg.teeth_gear
print(f"khk: m_n = {cfg.module_mm} mm, d_pinion = {d_p:.1f} mm, d_gear = {d_g:.1f} mm")

# %% [markdown]
# ## Tolerances by grade
#
# Eq. 14 needs `f_Ha` (profile slope deviation), `f_f` (form deviation) and the random
# amplitude `Err`. The `"bgu"` vectors do not depend on size; the ISO formulae use the
# normal module and the reference diameter (here the khk pinion's). ISO defines no
# roughness amplitude: the ISO sources reuse the `"bgu"` `Err` of the same grade number.
# Check against the worked example of the notes (ISO 2013, m = 3, d = 54, class 7:
# f_fa 13, f_Ha 11, F_a 17 um).

# %%
ref = profile_tolerances(7, 3.0, 54.0, "iso1328-2013")
print(ref)
assert (ref.f_f_um, ref.f_Ha_um, ref.F_a_um) == (13.0, 11.0, 17.0)

rows = []
for src, grades in (("bgu", range(1, 13)), ("iso1328-2013", range(1, 12)), ("iso1328-1995", range(0, 13))):
    for g in grades:
        t = profile_tolerances(g, cfg.module_mm, d_p, src, cfg.helix_angle_deg)
        rows.append(dict(source=src, grade=g, f_Ha_um=t.f_Ha_um, f_f_um=t.f_f_um, Err_um=t.random_amplitude_um))
tol = pd.DataFrame(rows)
print(tol.pivot(index="grade", columns="source", values=["f_Ha_um", "f_f_um"]).to_string())

fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True, sharey=True)
for ax, col, name in zip(axes, ("f_Ha_um", "f_f_um"), ("$f_{H\\alpha}$ (slope)", "$f_f$ (form)")):
    for src, mk in zip(tol.source.unique(), "os^"):
        t = tol[tol.source == src]
        ax.semilogy(t.grade, t[col], mk + "-", label=src)
    ax.axvline(7, color="gray", ls=":")
    ax.set(xlabel="quality grade", ylabel="tolerance [um]", title=f"{name}, khk pinion (d = {d_p:.0f} mm)")
    ax.legend(fontsize="small")
save(fig, "tolerances_by_grade")
plt.show()
g7 = tol[tol.grade == 7].set_index("source")
print("grade 7:\n", g7[["f_Ha_um", "f_f_um", "Err_um"]])
assert g7.loc["bgu", "f_Ha_um"] == 9.0 and g7.loc["bgu", "f_f_um"] == 11.0

# %% [markdown]
# The three sources agree within a factor of about 1.5 at grade 7 (each ISO step is a
# factor sqrt(2)). The simulations in the other notebooks use `ProfileErrorSpec(grade=7)`
# with the `"bgu"` source, as the group's model ("DIN7").
#
# ## Fig. 10 — per-slice profile errors over one mesh cycle
#
# One draw of DIN7 errors (`f_Ha`, `f_f` and `n` scattered +-10 % per tooth, random phase,
# uniform noise on 100 profile points). The errors are constant along the face width, so
# every slice carries the same profile; slice `n` at axial fraction `zeta` sits at
# `lam = lam_lead - zeta eps_beta/eps_alpha`, so a profile height appears along a
# *diagonal line* of the map (the contact line on the base plane).

# %%
spec = ProfileErrorSpec(grade=7)
errors = draw_profile_errors(jax.random.key(7), cfg, spec)
emap = per_slice_error_map(cfg, errors, n_lead=240, n_slices=60)
x = np.asarray(emap.mesh_periods)
y = np.asarray(emap.z_mm)
fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True, sharey=True)
for ax, e, name in zip(axes, (emap.e_pinion, emap.e_gear), ("pinion", "gear")):
    data = np.ma.masked_invalid(np.asarray(e).T * 1e6)
    im = ax.pcolormesh(x, y, data, shading="nearest", cmap="jet")
    fig.colorbar(im, ax=ax, label="profile error [um]")
    ax.set(xlabel="time since engagement [mesh periods]", title=f"({'a' if name == 'pinion' else 'b'}) {name}")
axes[0].set_ylabel("axial slice position [mm]")
fig.suptitle("Fig. 10: DIN7 profile errors of one tooth pair over its contact")
save(fig, "fig10_error_colormap")
plt.show()

ep, eg = np.asarray(emap.e_pinion) * 1e6, np.asarray(emap.e_gear) * 1e6
print(f"pinion error range {np.nanmin(ep):.1f} .. {np.nanmax(ep):.1f} um, gear {np.nanmin(eg):.1f} .. {np.nanmax(eg):.1f} um")
assert np.nanmax(np.abs(ep)) < 3 * (9 + 11)

# %% [markdown]
# As in the paper's Fig. 10, the pinion and gear maps are "flipped": the pinion's initial
# contact point (ds = 0) meets the gear's tip (ds = 1), so along the mesh the two profile
# coordinates run in opposite directions; and each line parallel to the contact line has a
# constant value (the profile is the same on every slice). Ours is drawn against time in
# mesh periods (x, to `eps_gamma = 2.65`) and the axial position (y); the paper's axes are
# unlabeled ("qualitative illustration").
#
# ## Excitation over a hunting period
#
# The mesh excitation is the stiffness-weighted error of all slices in contact,
# `F_e = sum_n k_n e_n` (Eq. 17 entered in the force vector). With 20:40 teeth the tooth
# combination repeats after `lcm(20, 40) = 40` meshes (the hunting period: 2 pinion
# revolutions, 1 gear revolution). Dividing by the mean GMS gives an equivalent
# transmission error.

# %%
exc = mesh_excitation(cfg, errors)
tau, force = force_over_hunting_period(exc, n_per_mesh=64)
tau, force = np.asarray(tau), np.asarray(force)
k_mean = 350.6e6          # N/m, mean GMS of khk (notebook 01)
exc0 = mesh_excitation(cfg, ideal_profile_errors(cfg))
_, f0 = force_over_hunting_period(exc0, n_per_mesh=64)
assert np.allclose(np.asarray(f0), 0.0)

fig, axes = plt.subplots(2, 1, figsize=(11, 6), constrained_layout=True)
axes[0].plot(tau, force, lw=0.7)
axes[0].set(xlabel="mesh periods", ylabel="$\\sum k_n e_n$ [N]",
            title=f"excitation over the hunting period ({exc.hunting_period} meshes), one DIN7 draw")
for m in range(0, exc.hunting_period + 1, cfg.teeth_pinion):
    axes[0].axvline(m, color="gray", ls=":", lw=0.8)
axes[1].plot(tau[: 4 * 64], 1e6 * force[: 4 * 64] / k_mean, lw=1)
axes[1].set(xlabel="mesh periods", ylabel="F / k_mean [um]", title="first 4 meshes (equivalent transmission error)")
save(fig, "excitation_hunting_period")
plt.show()
print(f"excitation: mean {force.mean():.0f} N, std {force.std():.0f} N, equivalent TE std "
      f"{1e6 * force.std() / k_mean:.2f} um (ideal profile: exactly 0)")
assert 0.1 < 1e6 * force.std() / k_mean < 30.0

# spectrum of the excitation over the hunting period: tooth-periodic content + mesh harmonics
F = np.abs(np.fft.rfft(force - force.mean())) / len(force) * 2
orders_gear = np.fft.rfftfreq(len(force), d=1.0 / 64) * cfg.teeth_gear      # per gear revolution
top = orders_gear[np.argsort(F)[::-1][:6]]
print("largest excitation components at gear orders:", np.round(np.sort(top), 2))
fig, ax = plt.subplots(figsize=(11, 4), constrained_layout=True)
plot_order_spectrum(orders_gear, F, [cfg.teeth_gear * h for h in (1, 2, 3)], (cfg.teeth_gear / cfg.teeth_pinion, 1.0),
                    ax=ax, n_sidebands=3, order_range=(0, 3.3 * cfg.teeth_gear), db=True, stems=True, units="N",
                    sideband_names=("pinion-shaft", "gear-shaft"), color="tab:purple",
                    title=f"excitation over the hunting period: line spectrum (one DIN7 draw; "
                          f"{exc.hunting_period} meshes = one gear revolution)")
ax.set_xlabel("gear-shaft order (cycles / gear revolution)")
save(fig, "excitation_spectrum")
plt.show()
print(f"notebook time {time.time() - T0:.1f} s")

# %% [markdown]
# The excitation has a mean (the errors' average, absorbed in the static deflection), a
# mesh-periodic part (the deterministic slope and sine terms seen through the moving
# contact line), and tooth-to-tooth variation (the scatter of `f_Ha`, `f_f`, `n`, the random
# phase and roughness), which repeats only after the hunting period: this is what produces
# the shaft-order sidebands around the mesh harmonics in notebook 05.

# %% [markdown]
# ## Replaying the group's model: its own DIN7 draw
#
# gearjax takes explicit per-tooth deviations too (`tooth_deviations`, `load_deviations`):
# here the matrices of one DIN7 draw of the group's public spur model (100 rows x 17
# pinion teeth, 100 x 38 gear teeth, in um, as that model applies them: rows uniform in
# radius, the gear's flipped), on the `bgu_spur_17_38` preset with that model's
# conventions (rows spread uniformly in time over the contact, spline between rows, the
# force looked up by the nominal input angle; docs/excitation.md). Its error mesh force
# is compared with the reference's (the 4th column of its signal) at the reference's
# sample times, 380 per mesh period.

# %%
import gearjax as _gj
from gearjax.mesh.deviations import load_deviations
from gearjax.presets import deviation_conventions_for
from gearjax.mesh.excitation import deviation_excitation
from gearjax.presets import gms_options_for

REF = Path(_gj.__file__).resolve().parents[1] / "tests" / "data" / "bgu-spur"
case = "s17_38_din7_seed11"
if (REF / f"{case}_errs_in_um.csv").is_file():
    spur = get_preset("bgu_spur_17_38")
    dev = load_deviations(REF / f"{case}_errs_in_um.csv", geometry=spur)
    exc_ref_conv = deviation_excitation(spur, dev, gms_options_for("bgu_spur_17_38"),
                                        deviation_conventions_for("bgu_spur_17_38"))
    sig = np.fromfile(REF / f"{case}_signal_short.f32", "<f4").reshape(-1, 4).astype(float)
    n_show = 380 * (17 if FAST else 38)                       # 1 (fast: 17 meshes) or 2 pinion revolutions
    tau_r = np.arange(sig.shape[0]) / 380.0
    f_gj = np.asarray(exc_ref_conv.force(tau_r))
    f_ref = sig[:, 3]
    diff = np.sqrt(np.mean((f_gj - f_ref) ** 2)) / np.std(f_ref)
    fig, axes = plt.subplots(2, 1, figsize=(11, 6), constrained_layout=True)
    axes[0].plot(tau_r[:n_show], f_ref[:n_show], lw=2.0, color="0.7", label="group's model")
    axes[0].plot(tau_r[:n_show], f_gj[:n_show], lw=0.8, color="tab:red", label="gearjax replay")
    axes[0].set(xlabel="mesh periods (nominal input angle)", ylabel="error mesh force [N]",
                title=f"{case}: replayed deviations, relative RMS difference {100 * diff:.2f} %")
    axes[0].legend(fontsize="small")
    axes[1].plot(tau_r[:n_show], f_gj[:n_show] - f_ref[:n_show], lw=0.7)
    axes[1].set(xlabel="mesh periods", ylabel="gearjax - reference [N]")
    save(fig, "replay_error_force")
    plt.show()
    print(f"error force: reference mean {f_ref.mean():.0f} N, std {f_ref.std():.0f} N; gearjax mean "
          f"{f_gj.mean():.0f} N, std {f_gj.std():.0f} N; RMS difference {100 * diff:.2f} % of the std")
    assert diff < 0.02
else:
    print(f"reference files not found in {REF}: skipping the replay")

# %% [markdown]
# The two forces coincide (0.08 % RMS difference; what is left is gearjax's own
# single-pair stiffness). The force jumps where a pair engages: the gear's tip meets the
# pinion's root side with the gear tooth's deviation at its tip, `k(0) e`. How the group's
# model and gearjax's physical default turn deviations into force, and what each
# convention does to the vibration, is in docs/excitation.md.
