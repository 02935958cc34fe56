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
# # 09 — Learning from gearjax's data: a fault classifier, and what it says of another simulator's signals
#
# gearjax exists to generate training data for gear diagnostics. Here the whole loop:
# batches streamed from a `DatasetSpec` (`gearjax.datasets.stream`: no store), the
# machine-independent features of each record (`gearjax.features`: order tracking to each
# wheel's shaft, synchronous averages, difference signal, condition indicators, the order
# spectrum normalised to the mesh order), a small equinox MLP trained with optax
# (`gearjax.classifier.train`), and the shipped model `gearjax/data/spur_fault_classifier.npz`
# (trained by `gearjax train-classifier` on the specs in `scripts/specs/classifier/`,
# docs/learning.md) applied to held-out draws, speeds, loads and tooth counts, and to the
# group's ten 17:38 records (`tests/data/bgu-spur`): signals gearjax did not make.
#
# `GEARJAX_FAST=1`: the training cell fits a two-class model on 24 streamed samples (0.3 s
# at 50 kHz; 96 otherwise) to show the API; the shipped model is used for everything after it.

# %%
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import gearjax
from gearjax import classifier as C
from gearjax import datasets
from gearjax.notebook import FAST, save  # noqa: E402

T0 = time.time()
ROOT = Path(gearjax.__file__).resolve().parents[1]
MODEL = Path(gearjax.__file__).resolve().parent / "data" / "spur_fault_classifier.npz"

# %% [markdown]
# ## Streamed batches, features, training
#
# `stream(spec, batch_size)` yields the samples of a spec as a store would hold them (the
# same keys: sample g is bit-identical to a store's sample g), so a training loop can draw
# fresh samples forever. `training_set` streams specs and computes every sample's features.

# %%
small = datasets.DatasetSpec.from_toml('''
presets = ["bgu_spur_17_38"]
speeds_rps = {dist = "uniform", low = 25.0, high = 40.0}
loads_nm = {dist = "uniform", low = 5.0, high = 20.0}
grades = {dist = "integer", low = 0, high = 7}
faults = ["healthy", {type = "destruction", wheel = "gear", tooth = 3, start = {dist = "uniform", low = 0.1, high = 0.3}, end = {dist = "uniform", low = 0.75, high = 0.95}}]
draws = %d
duration_s = 0.3
settle_s = 0.2
fs_hz = 50000.0
oversample = 4
channels = ["vertical"]
snr_db = {dist = "uniform", low = 20.0, high = 60.0}
seed = 9
''' % (12 if FAST else 48))
batch = next(datasets.stream(small, 4))
print({k: (v.shape if hasattr(v, "shape") else v) for k, v in batch.items() if k in ("signals", "fault_type", "speed_rps")})
data = C.training_set([small], options=C.FEATURE_OPTIONS)
held = np.arange(len(data["y"])) % 4 == 0
model_small = C.train(data["X"][~held], data["y"][~held], data["names"], C.FEATURE_OPTIONS, steps=1500)
acc = np.mean(model_small.predict(data["X"][held]) == data["y"][held])
print(f"{len(data['y'])} samples, {len(data['names'])} features; held-out accuracy {acc:.2f} "
      f"(healthy vs destruction)")
assert acc >= 0.75, acc      # a destroyed tooth's impacts are far above any healthy draw's

# %% [markdown]
# ## The shipped model: accuracy on held-out data
#
# Its training report (`gearjax train-classifier ... --json`, docs/learning.md) holds the
# confusion matrices of (a) held-out draws, (b) speeds and loads outside the training range,
# (c) a 19:41 pair (trained on 17:38 only). Rows: the true class; columns: the predicted.

# %%
import json  # noqa: E402

report = json.loads(MODEL.with_name("spur_fault_classifier_report.json").read_text())
if report is not None:
    keys = [k for k in report if k.startswith("held_out")]
    fig, axes = plt.subplots(1, len(keys), figsize=(5 * len(keys), 4.6))
    for ax, k in zip(np.atleast_1d(axes), keys):
        conf = np.asarray(report[k]["confusion"], float)
        ax.imshow(conf / np.maximum(conf.sum(1, keepdims=True), 1), cmap="Blues", vmin=0, vmax=1)
        for (i, j), v in np.ndenumerate(conf):
            if v:
                ax.text(j, i, int(v), ha="center", va="center", fontsize=8)
        ax.set_xticks(range(len(C.CLASSES)), C.CLASSES, rotation=60)
        ax.set_yticks(range(len(C.CLASSES)), C.CLASSES)
        ax.set_title(f"{k}: accuracy {report[k]['accuracy']:.2f}")
    fig.tight_layout()
    save(fig, "09_confusion")
    plt.show()

# %% [markdown]
# ## The group's ten records
#
# Five without a tooth fault (ideal, a DIN 7 draw, a profile slope, a form error,
# eccentricity) and five faults (missing tooth, breakage, partial-face spall, through-face
# cut, destruction), 258.4 kHz, 40 rps, from the group's own model
# (`studies/group_records_npz.py` writes them as the minimal .npz `gearjax classify`
# reads). The model never saw them; whatever it says is shown.

# %%
import importlib.util  # noqa: E402

spec_ = importlib.util.spec_from_file_location("group_records", ROOT / "studies" / "group_records_npz.py")
G = importlib.util.module_from_spec(spec_)
spec_.loader.exec_module(G)
model = C.FaultClassifier.load(MODEL)
rows = []
for stem, (what, truth) in G.RECORDS.items():
    p = model.predict_proba(C.record_features(G.load(stem), G.FS_HZ, G.SPEED_RPS, 17, 38, dict(model.options)))[0]
    cls = model.classes[int(np.argmax(p))]
    rows.append((what, truth, cls, float(p.max())))
    print(f"{what:22s} truth {truth:12s} -> {cls:12s} (p {p.max():.2f}); fault {'yes' if cls != 'healthy' else 'no'}")
detected = sum((c != "healthy") == (t != "healthy") for _, t, c, _ in rows)
typed = sum(c == t for _, t, c, _ in rows if t != "healthy")
print(f"fault / no fault right on {detected} of 10; fault type right on {typed} of 5")
print(f"notebook time {time.time() - T0:.0f} s")
