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
# # 08 — Tooth faults: GMS over the gear's revolution, signals, and a spall's depth recovered by gradient descent
#
# `gearjax.mesh.faults` changes the slices a fault covers (contact lost, thinner section, or
# a profile deviation; docs/faults.md). On the group's spur case `bgu_spur_17_38` we build
# the five faults of its reference runs with the reference's definitions, look at the
# faulty GMS over one revolution of the gear (the faulted tooth meets every pinion tooth),
# simulate the signals, and finally recover the depth of a shallow spall from a simulated
# "measured" signal by gradient descent (optax) through the whole simulator.
#
# `GEARJAX_FAST=1`: 0.06 s kept after 0.02 s settling (full: 0.2 s after 0.25 s).

# %%
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
import optax
from IPython.display import display

import gearjax  # noqa: F401
from gearjax.dynamics.simulate import Simulator
from gearjax.mesh import faults as F
from gearjax.mesh.stiffness import GMSOptions
from gearjax import diagnostics as D
from gearjax.plots.diagnostics import plot_tsa_difference, rotate_revolution
from gearjax.plots.gms import plot_gms_fault_zoom
from gearjax.plots.signals import plot_signal_comparison
from gearjax.presets import get_preset, get_train, gms_options_for

from gearjax.notebook import FAST, save  # noqa: E402

T0 = time.time()
PRESET = "bgu_spur_17_38"
SPEED, LOAD, FS = 40.0, 10.0, 50_000.0
DUR, SETTLE = (0.06, 0.02) if FAST else (0.2, 0.25)
cfg, opts = get_preset(PRESET), gms_options_for(PRESET)
FAULTS = {   # the reference's five cases (tests/data/bgu-spur/README.md), on gear tooth 0
    "missing tooth": "missing:wheel=gear,tooth=0",
    "tooth breakage": "breakage:wheel=gear,tooth=0,height_mm=5,extent_mm=12,tip_loss_mm=3",
    "partial face (spall)": "spall:wheel=gear,tooth=0,start=0.2,end=0.8,depth_coef=0.5,band_mm=0:2",
    "through face": "through:wheel=gear,tooth=0,start=0.2,end=0.8,depth_coef=0.5,contact=kept",
    "tooth destruction": "destruction:wheel=gear,tooth=0,start=0.2142857,end=0.9285714",
}
faults = {k: F.parse_fault(v) for k, v in FAULTS.items()}

# %% [markdown]
# ## Faulty GMS over one gear revolution (38 mesh cycles)
#
# Pair 0 (gear tooth 0 with pinion tooth 0) engages at mesh count 0; the faulted pair is in
# contact for eps_alpha = 1.61 mesh cycles. Elsewhere the GMS is the healthy one.

# %%
def slug(name):
    return "".join(c if c.isalnum() else "_" for c in name.split(" (")[0])


gms = {}
for name, f in faults.items():      # one figure per fault: the gear's revolution, and its first 3.5 mesh cycles
    fg = F.faulty_gms(cfg, [f], opts, n_per_mesh=256)
    gms[name] = fg
    tau, k, h = (np.asarray(a) for a in (fg.tau, fg.gms, fg.healthy))
    fig = plot_gms_fault_zoom(tau, k, h, (0.0, 3.5), fault_label=name,
                              title=f"{PRESET}: GMS with a {name} on gear tooth 0 ({FAULTS[name]}), and healthy")
    save(fig, f"08_faulty_gms_{slug(name)}")
    display(fig)
    changed = np.nonzero(np.abs(k - h) > 1e-6 * h)[0]
    print(f"{name:22s}: faulted mesh cycles [{tau[changed[0]]:.3f}, {tau[changed[-1]]:.3f}], "
          f"min GMS {k.min() / 1e6:6.1f} N/um (healthy {h.min() / 1e6:.1f}), period {fg.n_periods} meshes")
    assert fg.n_periods == 38 and changed[0] == 0 and tau[changed[-1]] < 1.62
assert float(np.min(np.asarray(gms["missing tooth"].gms))) > -1.0       # the lost pair cancels exactly

# %% [markdown]
# ## Signals
#
# Vertical acceleration (g) of the healthy pair and of each fault. A missing or broken
# tooth makes an impact once per gear revolution (every 55.9 ms at 40 rps): the kurtosis
# rises far above the healthy value; the partial face fault (2 mm of 15 mm of the face) is
# barely visible, as in the reference (its RMS and kurtosis stay within 1 % of healthy).

# %%
kw = dict(fs_hz=FS, duration_s=DUR, settle_s=SETTLE, channels=("vertical",))
train = get_train(PRESET)
sig = {"healthy": np.asarray(Simulator(train, **kw).run(SPEED, LOAD))[0]}
for name, f in faults.items():
    sig[name] = np.asarray(Simulator(train, faults=[f], **kw).run(SPEED, LOAD))[0]
t = SETTLE + np.arange(sig["healthy"].size) / FS


def kurtosis(x):
    x = x - x.mean()
    return float(np.mean(x**4) / np.mean(x**2) ** 2)


geo = train.stages[0].geometry
z_p, z_g = int(geo.teeth_pinion), int(geo.teeth_gear)
f_mesh = SPEED * z_p
# gear tooth 0 engages at t = 0 and then once per gear revolution (z_g meshes)
marks = np.arange(np.ceil(t[0] * f_mesh / z_g), np.floor(t[-1] * f_mesh / z_g) + 1) * z_g / f_mesh
for name in faults:    # healthy beside each fault, one amplitude scale; their Welch PSDs overlaid
    fig = plot_signal_comparison(t, {"healthy": sig["healthy"], name: sig[name]}, FS, mesh_hz=f_mesh,
                                 marks={name: marks}, mark_label="gear tooth 0 engages",
                                 title=f"{PRESET}: healthy vs {name} ({SPEED:g} rps, {LOAD:g} N m, vertical)")
    save(fig, f"08_fault_signals_{slug(name)}")
    display(fig)
for name, y in sig.items():
    print(f"{name:22s} RMS {np.std(y):8.1f} g   kurtosis {kurtosis(y):6.1f}")
assert kurtosis(sig["missing tooth"]) > 5 * kurtosis(sig["healthy"])

# %% [markdown]
# The TSA over one gear revolution (x: the gear's angle from tooth 0's engagement, so the
# faulted tooth sits at 0 deg; shaded: its passage through the mesh) and the difference
# signal (the TSA less its mesh harmonics and their first sidebands), healthy beside
# faulty. In fast mode the record holds about one gear revolution, so the "average" is that
# revolution; the full run averages several.

# %%
eps = float(geo.summary()["total_contact_ratio"])
start = SPEED * t[0] * z_p / z_g                       # gear revolutions since tooth 0 engaged (t = 0)
tsa, ind = {}, {}
for name, y in sig.items():
    ind[name] = D.condition_indicators(y, FS, z_g, speed_rps=SPEED, shaft_ratio=z_p / z_g)
    tsa[name] = rotate_revolution(D.time_synchronous_average(y, FS, speed_rps=SPEED, shaft_ratio=z_p / z_g,
                                                             samples_per_rev=ind[name]["samples_per_rev"]), start)
for name in faults:
    fig = plot_tsa_difference(tsa["healthy"], tsa[name], z_g, fault_tooth=0, contact_ratio=eps, wheel="gear",
                              indicators=(ind["healthy"], ind[name]),
                              title=f"{PRESET}: TSA and difference signal over one gear revolution, healthy vs {name}")
    save(fig, f"08_fault_tsa_{slug(name)}")
    display(fig)

# %% [markdown]
# ## The fault's signature: difference from the healthy signal
#
# Same operating point, same start: the difference isolates what each fault adds. (The
# diagnostic "difference signal" of a measured record, the synchronous average with the
# mesh harmonics removed, needs several gear revolutions; `gearjax.signals`.)

# %%
fig, ax = plt.subplots(figsize=(8, 3.5))
for name in faults:
    ax.plot(t * 1e3, sig[name] - sig["healthy"], lw=0.6, label=name)
ax.set_xlabel("time [ms]")
ax.set_ylabel("faulty - healthy [g]")
ax.legend(fontsize=7)
fig.tight_layout()
save(fig, "08_fault_difference")

# %% [markdown]
# ## Recovering a spall's depth by gradient descent
#
# A shallow spall (25 um deep, 20-60 % of the contact span, over the first 6 mm of the face)
# that stays in contact (`contact="kept"`: the recess is a profile deviation and thins the
# section). In smooth mode the simulated signal is differentiable in the depth
# (`F.with_sizes` replaces it by a tracer; the GMS table and the fault's force are swapped
# into one compiled simulator). From a start at 10 um, Adam on the normalised squared
# difference to the "measured" signal recovers the depth in about ten steps.

# %%
sopts = GMSOptions(path="reference", load_angle="pressure")          # smooth mode, the preset's conventions
strain = get_train(PRESET, gms=sopts)
TRUE_UM = 25.0
spall = F.FaceFault(tooth=0, start=0.2, end=0.6, depth_um=TRUE_UM, band_mm=(0.0, 6.0), contact="kept")
rsim = Simulator(strain, fs_hz=FS, duration_s=0.04, settle_s=0.04, channels=("vertical",), faults=[spall],
                 n_phase=128)
m = rsim.system.meshes[0]
# keep the linear split of the propagators fixed while the table changes
rsim = eqx.tree_at(lambda s: s.system.meshes[0].k_lin, rsim, jnp.mean(m.gms), is_leaf=lambda x: x is None)
tau = jnp.arange(m.gms.shape[-1], dtype=jnp.float64) / 128


def signal(depth_um):
    g, _, force = F.faulty_gms_at(cfg, [F.with_sizes(spall, depth_um=depth_um)], tau, sopts, n_fine=513,
                                  n_strips=12, validate=False)
    s = eqx.tree_at(lambda q: (q.system.meshes[0].gms, q.fault_forces[0].values), rsim, (g, force))
    return s(SPEED, LOAD)[0]


measured = jax.jit(signal)(TRUE_UM)


def loss(depth_um):
    return jnp.mean((signal(depth_um) - measured) ** 2) / jnp.mean(measured**2)


step = jax.jit(jax.value_and_grad(loss))
depth = jnp.asarray(10.0, jnp.float64)         # not weakly typed: the updates keep its type (one compile)
opt = optax.adam(3.0, b1=0.3)                  # little momentum: no overshoot on this one-parameter loss
state = opt.init(depth)
history = []
for i in range(20):
    val, g = step(depth)
    upd, state = opt.update(g, state)
    depth = optax.apply_updates(depth, upd)
    history.append((float(val), float(depth)))
fig, ax = plt.subplots(figsize=(6, 3))
ax.plot([h[1] for h in history])
ax.axhline(TRUE_UM, color="k", ls="--")
ax.set_xlabel("Adam step")
ax.set_ylabel("spall depth [um]")
fig.tight_layout()
save(fig, "08_spall_recovery")
print(f"recovered depth {float(depth):.2f} um (true {TRUE_UM} um, start 10 um), loss {history[-1][0]:.2e}")
assert abs(float(depth) / TRUE_UM - 1) < 0.05
print(f"notebook time {time.time() - T0:.0f} s")
