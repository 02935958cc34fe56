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
# # 03 — Vibration signals: ideal vs DIN7 (Fig. 11), natural frequencies and modes
#
# The 13-DOF model (Eq. 1) of the `khk` train (the reconstructed KHK pair on the rig of the
# group's spur model) is integrated by `gearjax.dynamics.simulate.Simulator` with exact modal
# propagators. We compare an ideal profile with a DIN7 draw (Fig. 11), then look at the
# natural frequencies and mode shapes of the cycle-averaged system, which explain where
# the signals' energy sits.
#
# `GEARJAX_FAST=1`: 20 kHz sampling, 0.05 s settling, 0.05 s kept (full: 50 kHz, the
# automatic settling of 7 time constants, 0.2 s).

# %%
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import gearjax  # noqa: F401
from gearjax.mesh.deviations import ProfileErrorSpec, DeviationConventions
from gearjax.dynamics.assembly import modal_basis
from gearjax.signals import welch_psd
from gearjax.plots.signals import plot_psd
from gearjax.dynamics.simulate import SimResult, Simulator
from gearjax.presets import get_train, profile_errors_for
from gearjax.random import draw_keys

from gearjax.notebook import FAST, save  # noqa: E402  (GEARJAX_FAST, GEARJAX_FIG_DIR)


T0 = time.time()
FS = 20_000.0 if FAST else 50_000.0
DUR = 0.05 if FAST else 0.2
SETTLE = 0.05 if FAST else None
SPEED, LOAD = 30.0, 15.0          # rps, N m: a point of the KHK experimental programme (Table 3)
train = get_train("khk")
sim = Simulator(train, fs_hz=FS, duration_s=DUR, settle_s=SETTLE)
print(f"fs = {FS:g} Hz, kept {DUR} s after {sim.settle_s:.3f} s settling, {sim.steps} steps per sample")

# %% [markdown]
# ## Fig. 11 — ideal vs DIN7 vibration signal
#
# Vertical acceleration (sum of both wheels, in g, as the group's model), plotted along the
# pinion's rotation. With the ideal profile the only excitation is the GMS variation
# (parametric, at the mesh frequency `20 x 30 = 600 Hz` and harmonics); with DIN7 errors the
# displacement excitation adds tooth-to-tooth variation and roughness.

# %%
# One batched run of two lanes (one compilation): lane 0 ideal, lane 1 DIN7. The ideal
# lane uses the DIN7 excitation tables multiplied by zero (the excitation is linear in the
# errors), which is exactly the ideal profile with the same compiled code.
keys = jax.random.split(jax.random.key(0), 2)
exc = sim.draw_excitations(keys, ProfileErrorSpec(grade=7))
exc = tuple(x.scaled(jnp.array([0.0, 1.0])) for x in exc)
y = np.asarray(sim.run_batch(jnp.full(2, SPEED), jnp.full(2, LOAD), exc))
t_sig = sim.settle_s + np.arange(sim.n_out) / FS
ideal, din7 = (SimResult(t=t_sig, channels={c: y[i:i + 1, j] for j, c in enumerate(sim.channel_names)}, fs_hz=FS,
                         speed_rps=SPEED, load_nm=LOAD, meta={}) for i in (0, 1))
rev = (ideal.t - ideal.t[0]) * SPEED
fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True, sharey=True, constrained_layout=True)
for ax, r, name in zip(axes, (ideal, din7), ("(a) ideal profile", "(b) DIN7 profile")):
    ax.plot(rev, r.channels["vertical"][0], lw=0.7)
    ax.set(ylabel="vertical acceleration [g]", title=f"{name}: RMS {r.rms()['vertical']:.3f} g")
axes[1].set_xlabel("pinion rotation [rev]")
fig.suptitle(f"Fig. 11: khk at {SPEED:g} rps, {LOAD:g} N m")
save(fig, "fig11_ideal_vs_din7")
plt.show()
ri, rd = ideal.rms(), din7.rms()
for ch in sim.channel_names:
    print(f"{ch:10s} RMS ideal {ri[ch]:.4f} g   DIN7 {rd[ch]:.4f} g   ratio {rd[ch] / ri[ch]:.2f}")
assert all(np.isfinite(v) for v in list(ri.values()) + list(rd.values()))
assert rd["vertical"] > ri["vertical"], "the profile errors must raise the vibration level (Fig. 11)"

# %% [markdown]
# As in the paper, the DIN7 signal has a higher level and is less regular: the ideal signal
# repeats every mesh period, the DIN7 one only over the hunting period (40 meshes). Our
# amplitudes are not the paper's: the rig parameters are those of the group's public spur
# model (bearings, shafts, brake), not the KHK rig's, which the paper does not list.
#
# ## Natural frequencies and mode shapes
#
# Modes of the cycle-averaged system (`K_mean`, `M`), as used for the modal damping
# (zeta = 0.05 for every mode). DOF order: `x, y, z, theta, phi, psi` of the gear, the same
# of the pinion, then the brake rotation.

# %%
system = sim.system
w, Phi = modal_basis(system.mass, system.K_mean())
f_hz = np.asarray(w) / (2 * np.pi)
Phi = np.asarray(Phi)
names = list(train.dof_names)
print(" mode   f [Hz]   dominant DOFs (share of modal kinetic energy)")
shares = (Phi**2) * np.asarray(system.mass)[:, None]
shares = shares / shares.sum(0, keepdims=True)
for i in range(len(f_hz)):
    top = np.argsort(shares[:, i])[::-1][:3]
    print(f"{i + 1:5d} {f_hz[i]:9.1f}   " + ", ".join(f"{names[j]} {100 * shares[j, i]:.0f}%" for j in top))
assert np.all(np.diff(f_hz) >= -1e-6) and f_hz[0] > 10.0
assert np.allclose(f_hz, sim.natural_frequencies_hz, rtol=1e-8)

n_show = 8
fig, axes = plt.subplots(2, 4, figsize=(14, 5.5), sharey=True, constrained_layout=True)
for i, ax in enumerate(axes.ravel()[:n_show]):
    v = shares[:, i]
    ax.bar(range(len(names)), v, color="tab:blue")
    ax.set_title(f"mode {i + 1}: {f_hz[i]:.0f} Hz", fontsize="small")
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels(names, rotation=90, fontsize=6)
axes[0, 0].set_ylabel("kinetic-energy share")
axes[1, 0].set_ylabel("kinetic-energy share")
fig.suptitle("mode shapes of the averaged khk system (share of each DOF in the modal kinetic energy)")
save(fig, "mode_shapes")
plt.show()

# %% [markdown]
# Where the response sits: the PSD of the DIN7 signal with the mesh harmonics and the
# natural frequencies marked. Mesh harmonics that fall near a mode carrying `y` motion are
# amplified: this is the resonance effect behind the speed dependence of the RMS studied in
# notebook 04.

# %%
f, p = welch_psd(din7.channels["vertical"][0], FS, nperseg=min(4096, din7.channels["vertical"].shape[-1]))
fig, ax = plt.subplots(figsize=(10, 4), constrained_layout=True)
f_mesh = SPEED * train.stages[0].geometry.teeth_pinion
plot_psd(f, p, ax=ax, mesh_hz=f_mesh, n_harmonics=int(FS / 2 / f_mesh), freq_range=(0.0, FS / 2),
         label="DIN7 vertical", title=f"DIN7 vertical acceleration: Welch PSD ({2 * (f.size - 1)} points)")
for i, fn in enumerate(f_hz[f_hz < FS / 2]):     # plot_psd's frequency axis is in kHz
    ax.axvline(fn / 1e3, color="tab:red", ls="--", lw=0.8, label="natural frequencies" if i == 0 else None)
ax.legend(loc="lower center", fontsize="x-small", framealpha=0.9, ncol=3)
save(fig, "psd_modes")
plt.show()
print(f"notebook time {time.time() - T0:.1f} s")

# %% [markdown]
# ## DIN7 spread against the group's model
#
# On the `bgu_spur_17_38` preset (the group's public spur model) at 40 rps, 10 N m, the
# reference gives the RMS of five DIN7 seeds. gearjax's own DIN7 draws are simulated with
# the reference's deviation conventions (`profile_errors_for`: rows uniform in
# radius, spline, the error force looked up by the nominal input angle) and with the
# physical default (the error force at the stiffness' phase, exact Eq. 14, linear
# noise); docs/excitation.md explains the difference (mostly the lookup phase). Full
# mode: 10 draws of full hunting-cycle records (0.95 s, as the reference's); fast mode:
# 2 draws of 0.1 s.

# %%
REF = Path(gearjax.__file__).resolve().parents[1] / "tests" / "data" / "bgu-spur"
if (REF / "s17_38_din7_seeds.csv").is_file():
    seeds = np.loadtxt(REF / "s17_38_din7_seeds.csv", delimiter=",", skiprows=1)[:, 1]
    n_draws, dur_b = (2, 0.1) if FAST else (10, 0.95)
    sim_b = Simulator(get_train("bgu_spur_17_38"), fs_hz=50_000.0, duration_s=dur_b, settle_s=0.25,
                      channels=("vertical",))
    groups = {"reference's conventions": profile_errors_for("bgu_spur_17_38", grade=7),
              "physical conventions": ProfileErrorSpec(grade=7, conventions=DeviationConventions())}
    # lane 0 of each batch: the same tables times zero, i.e. ideal gears (the excitation is
    # linear in the errors); lanes 1..n: the draws of `simulate(seed=0, draws=n_draws)`
    lanes = jnp.concatenate([jnp.zeros(1), jnp.ones(n_draws)])
    rms_b, rms_ideal_b = {}, {}
    for k, s in groups.items():
        exc_b = sim_b.draw_excitations(draw_keys(0, [0] + list(range(n_draws))), s)
        y_b = np.asarray(sim_b.run_batch(jnp.full(n_draws + 1, 40.0), jnp.full(n_draws + 1, 10.0),
                                         tuple(x.scaled(lanes) for x in exc_b)))[:, 0]
        rms_ideal_b[k], rms_b[k] = np.std(y_b[0]), np.std(y_b[1:], axis=-1)
    fig, ax = plt.subplots(figsize=(8, 4), constrained_layout=True)
    rows = [("group's model (seeds 1-5)", seeds)] + list(rms_b.items())
    for i, (name, v) in enumerate(rows):
        ax.plot(np.full(len(v), i) + np.linspace(-0.1, 0.1, len(v)), v, "o", ms=6)
        ax.hlines(np.mean(v), i - 0.25, i + 0.25, color="k")
        print(f"{name:28s} mean {np.mean(v):6.1f} g, CV {100 * np.std(v, ddof=1) / np.mean(v):4.1f} %  "
              + " ".join(f"{x:.1f}" for x in v))
    ax.axhspan(seeds.min(), seeds.max(), color="0.9", zorder=0)
    ax.set_xticks(range(len(rows)))
    ax.set_xticklabels([r[0] for r in rows], fontsize="small")
    ax.set(ylabel="vertical RMS [g]", title=f"bgu_spur_17_38, DIN7, 40 rps, 10 N m ({n_draws} gearjax draws, "
                                            f"{dur_b} s each)")
    save(fig, "din7_spread_vs_reference")
    plt.show()
    r_ref, r_phy = (np.mean(v) for v in rms_b.values())
    assert r_ref > r_phy                       # the nominal lookup raises the DIN7 level
    # ideal gears against the group's model (its s17_38_ideal_summary.txt: 181.287 g vertical):
    # -1.8 % (tests/test_dynamics.py::test_bgu_ideal_against_reference, the 9.1 kHz mode's band),
    # the same in both groups (their conventions differ only in the error force); within 3 %
    summary = dict(ln.split(None, 1) for ln in (REF / "s17_38_ideal_summary.txt").read_text().splitlines()[1:]
                   if len(ln.split(None, 1)) == 2)
    rms_ref_ideal = float(summary["rms_vrt_g"])
    for k, v in rms_ideal_b.items():
        print(f"ideal, {k}: {v:.2f} g against the group's model {rms_ref_ideal:.3f} g ({100 * (v / rms_ref_ideal - 1):+.2f} %)")
    assert all(abs(v / rms_ref_ideal - 1) < 0.03 for v in rms_ideal_b.values())
    if not FAST:                               # full records: the reference's distribution
        assert seeds.min() <= r_ref <= seeds.max() and abs(r_ref / seeds.mean() - 1) <= 0.05
else:
    print(f"reference files not found in {REF}: skipping the comparison with the group's model")
print(f"notebook time {time.time() - T0:.1f} s")

# %% [markdown]
# With the reference's conventions gearjax's DIN7 draws fall inside the reference's seeds
# (full mode: mean 213.9 g against 216.3 g, CV 4.2 % against 5.8 %); with the physical
# conventions the level is about 10 % lower, below every seed: the group's model looks
# its error force up by the prescribed motor angle while its stiffness follows the
# pinion, so every engagement meets the deviation's force 0.025 mesh periods (the input
# shaft's twist) away from the new pair's stiffness.
