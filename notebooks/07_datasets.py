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
# # 07 — Simulated datasets for machine learning
#
# The paper notes that "the profile errors add scattering to the data, which may be
# utilized for generating large and diverse database for training". `gearjax.datasets`
# does that: a `DatasetSpec` (a TOML file) defines a grid
# `presets x grades x speeds x loads x draws`; `generate` simulates it in batches into a
# zarr store (crash-safe, resumable, bit-reproducible for any chunking, every chunk
# checksummed); `open_dataset` opens it with xarray; `iter_batches` feeds a training
# loop. CLI equivalent: `gearjax dataset --spec scripts/specs/small.toml --out small.zarr`
# (and `gearjax dataset --verify small.zarr` to check it).
#
# `GEARJAX_FAST=1`: a 16-sample spec of 0.05 s signals; full: `scripts/specs/small.toml`
# (64 samples of 0.2 s).

# %%
import tempfile
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import gearjax
from gearjax import datasets

from gearjax.notebook import FAST, save  # noqa: E402  (GEARJAX_FAST, GEARJAX_FIG_DIR)


T0 = time.time()
ROOT = Path(gearjax.__file__).resolve().parents[1]
small = ROOT / "scripts" / "specs" / "small.toml"
if small.is_file():
    print(small.read_text())

# %% [markdown]
# ## A small spec
#
# The spur preset of the group's model, two speeds, two loads, grades 5 and 8 (of the
# `"bgu"` tolerance source; 0 would be ideal gears), several draws each.

# %%
if FAST or not small.is_file():
    spec = datasets.DatasetSpec(presets=("bgu_spur_17_38",), speeds_rps=(10.0, 15.0), loads_nm=(2.0, 5.0),
                                grades=(5, 8), draws=2, duration_s=0.05, settle_s=0.05, fs_hz=20_000.0,
                                channels=("vertical", "horizontal"), seed=0)
else:
    spec = datasets.load_spec(small)
print(spec)
n_samples = len(spec.presets) * len(spec.grades) * len(spec.speeds_rps) * len(spec.loads_nm) * spec.draws
print("samples:", n_samples)

# %%
work = Path(tempfile.mkdtemp(prefix="gearjax_nb07_"))
store = work / "small.zarr"
t1 = time.perf_counter()
info = datasets.generate(spec, store)
print(f"generated in {time.perf_counter() - t1:.1f} s:", info)
print(f"{info['kept_draw_seconds_per_s']:.3g} s of signal per s (Simulator build and compile excluded)")
check = datasets.verify(store)                # every chunk against its checksums
print(f"verified: {check['ok']}/{check['chunks']} chunks ok")
assert check["ok"] == check["chunks"]

# %% [markdown]
# ## The store, opened with xarray
#
# `signals (sample, channel, time)` float32 plus one label per sample (preset, grade,
# speed, load, draw, seed, valid); the spec is in the attributes.

# %%
ds = datasets.open_dataset(store)
print(ds)
assert ds.sizes["sample"] == n_samples
assert bool(ds["valid"].all())

sig = ds["signals"].load()
rms = sig.std("time")
df = rms.sel(channel="vertical").to_dataframe(name="rms_vertical_g").reset_index()
summary = df.groupby(["grade", "speed_rps", "load_nm"])["rms_vertical_g"].agg(["mean", "std"])
print(summary)
assert np.all(np.isfinite(sig.values))

# %% [markdown]
# ## A sample against an independent integrator
#
# Sample g is the draw `gearjax.random.draw_keys(seed, [g])` at its labels, simulated by the
# spec's (modal) method; the `Simulator`'s own ETDRK4 integration of the same draw is an
# independent solution of the same equations. At 2.5 us steps (converged to 0.1 %) the
# store's last sample (grade 8, 15 rps, 5 N m: spur engagement jumps at 20 kHz, the modal
# method's hard case) is 2.42 % below it on both channels: asserted within 3.6 % (1.5x).
# That is more than the 1 % that tests/test_datasets.py::test_sample_equals_single_simulation
# achieves on its spec (16 kHz, 0.01 s settle) and is not yet explained (docs/testing.md).

# %%
import jax  # noqa: E402

from gearjax import ProfileErrorSpec, Simulator, get_train  # noqa: E402
from gearjax.random import draw_keys  # noqa: E402

g = n_samples - 1                                   # the highest grade, speed and load
lab = {k: ds[k].values[g] for k in ("preset", "grade", "speed_rps", "load_nm")}
sim_g = Simulator(get_train(str(lab["preset"])), fs_hz=spec.fs_hz, duration_s=spec.duration_s,
                  settle_s=spec.settle_s, channels=spec.channels, max_step_us=2.5)   # converged to 0.1 %
exc_g = sim_g.draw_excitations(draw_keys(spec.seed, [g]), ProfileErrorSpec(grade=int(lab["grade"]), source=spec.source))
etd = np.asarray(sim_g.run(float(lab["speed_rps"]), float(lab["load_nm"]), jax.tree_util.tree_map(lambda v: v[0], exc_g)))
rel = np.std(sig.values[g], axis=-1) / np.std(etd, axis=-1) - 1
print(f"sample {g} ({lab}): store RMS / ETDRK4 RMS - 1 per channel: {np.round(rel, 5)}")
assert np.max(np.abs(rel)) < 0.036

fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
t = np.arange(ds.sizes["time"]) / spec.fs_hz
for g in spec.grades:
    i = int(np.flatnonzero(ds["grade"].values == g)[0])
    axes[0].plot(t, sig.isel(sample=i).sel(channel="vertical"), lw=0.7,
                 label=f"grade {g}, {float(ds['speed_rps'][i]):g} rps, {float(ds['load_nm'][i]):g} N m")
axes[0].set(xlabel="time [s]", ylabel="vertical [g]", title="one sample per grade")
axes[0].legend(fontsize="small")
for g, mk in zip(spec.grades, "os"):
    d = df[df.grade == g]
    axes[1].plot(d.speed_rps + 0.1 * (d.load_nm - d.load_nm.mean()), d.rms_vertical_g, mk, alpha=0.7, label=f"grade {g}")
axes[1].set(xlabel="speed [rps] (jittered by load)", ylabel="RMS vertical [g]", title="scatter of the draws")
axes[1].legend(fontsize="small")
save(fig, "dataset_overview")
plt.show()

# %% [markdown]
# ## Feeding a training loop
#
# `iter_batches` yields dicts of numpy arrays (no torch dependency). A PyTorch
# `DataLoader` sketch, run only where torch is installed (it is not a gearjax dependency):

# %%
batches = list(datasets.iter_batches(store, batch_size=8, shuffle=True, seed=0))
print(f"{len(batches)} batches; first: signals {batches[0]['signals'].shape} {batches[0]['signals'].dtype}, "
      f"grades {batches[0]['grade']}")
assert sum(len(b["sample"]) for b in batches) == n_samples

try:
    import torch
    from torch.utils.data import DataLoader, IterableDataset
except ImportError:
    torch = None
    print("torch is not installed: skipping the DataLoader sketch")

if torch is not None:
    class GearStore(IterableDataset):
        """Grade classification: x = (channel, time) signal, y = grade index."""

        def __init__(self, path, batch_size=8, epoch_seed=0):
            self.path, self.batch_size, self.seed = path, batch_size, epoch_seed

        def __iter__(self):
            for b in datasets.iter_batches(self.path, self.batch_size, shuffle=True, seed=self.seed):
                y = np.searchsorted(np.asarray(spec.grades), b["grade"])
                yield torch.from_numpy(b["signals"]), torch.from_numpy(y)

    loader = DataLoader(GearStore(store), batch_size=None)
    x, y = next(iter(loader))
    print("torch batch:", tuple(x.shape), x.dtype, y.tolist())
print(f"notebook time {time.time() - T0:.1f} s")
