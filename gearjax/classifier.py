"""A gear-fault classifier on `gearjax.features`: trained on gearjax's streams alone.

- `CLASSES`: "healthy" and each fault type gearjax models, named as in the fault spec
  syntax (docs/faults.md): missing, breakage, spall, through, destruction, crack.
- `training_set(specs, ...)`: the features (`gearjax.features.features`) and classes of
  every sample of dataset specs, streamed (`gearjax.datasets.stream`, no store); the
  machine of a sample (tooth counts, speed) from its labels and preset.
- `FaultClassifier`: a standardisation of the (log-scaled) features and a small MLP
  (equinox), trained with optax (Adam, class-balanced cross entropy) by `train`;
  `predict_proba`, `predict`; `save` / `load` (one .npz: weights, scaler, classes and the
  feature options).

The features are normalised to each wheel's shaft angle and the mesh order and band
limited in mesh orders, so a model trained on one machine can be applied to records of
another speed, sampling rate and tooth counts; how well it holds is what the held-out
reports of `gearjax train-classifier` measure (docs/learning.md).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Optional, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _checks
from .features import feature_names, features

__all__ = ["CLASSES", "FEATURE_OPTIONS", "FAULT_LABELS", "FaultClassifier", "training_set", "cache_key", "train", "record_features",
           "transform_features"]

#: the feature options of `gearjax train-classifier` (gearjax.features): the band up to 16
#: mesh orders (a fault's impulses excite the mesh resonances: on bgu_spur_17_38 3.7, 4.5
#: and 9.1 kHz, 5.4-13.4 mesh orders at 40 rps; a 5.5-order band holds 1e-4 of a record's
#: power at 20 rps; 17 orders stay inside the 0.4 fs passband of a 50 kHz record's
#: anti-alias filter up to 19 x 60 rps), the difference signal's floor at
#: 0.1 of the TSA's RMS (above gearjax's own ideal-gear residual, 0.01-0.09; a
#: noise-free record of identical teeth then reads as healthy, not as round-off ratios)
FEATURE_OPTIONS = {"band_mesh_orders": 16.0, "floor": 0.1}
CLASSES = ("healthy", "missing", "breakage", "spall", "through", "destruction", "crack")
#: dataset label `fault_type` -> class name (the store's labels name the through-face fault in full)
FAULT_LABELS = {"healthy": "healthy", "missing": "missing", "breakage": "breakage", "spall": "spall",
                "through_face": "through", "through": "through", "destruction": "destruction", "crack": "crack"}
# features that are positive and heavy-tailed (kurtosis-like, ratios): used as log
_LOG = ("fm0", "fm4", "envelope_kurtosis", "residual", "peak_tooth", "record_kurtosis", "record_crest",
        "mesh_h1", "mesh_h2", "mesh_h3")


def transform_features(names: Sequence[str], X: np.ndarray) -> np.ndarray:
    """The model's inputs: the log of the positive heavy-tailed features (`_LOG`, floored
    at 1e-12), the others as they are; NaN (a vanishing difference signal) -> 0 after the
    log (the value of a perfectly regular mesh's ratio 1)."""
    X = np.array(X, np.float64, copy=True)
    for j, n in enumerate(names):
        if any(n.endswith(k) for k in _LOG):
            X[:, j] = np.log(np.maximum(X[:, j], 1e-12))
    return np.where(np.isfinite(X), X, 0.0)


def record_features(x, fs_hz: float, speed_rps: float, z_pinion: int, z_gear: int, options: Optional[dict] = None):
    """`feature_vector` of one record x (T,) or several (k, T): (k, n_features) float64."""
    f = features(np.asarray(x, np.float64), fs_hz, speed_rps, z_pinion, z_gear, **(options or {}))
    return np.atleast_2d(np.stack([np.asarray(f[n], np.float64) for n in _names(options)], -1))


def _names(options: Optional[dict]) -> tuple:
    """`feature_names` for the feature options (the ones that set the spectrum bins)."""
    return feature_names(**{k: v for k, v in (options or {}).items() if k in ("bin_width", "max_mesh_order")})


def _teeth(spec, lab: dict, i: int) -> tuple:
    """(z_p, z_g) of sample i of a batch: its drawn counts, else its group's geometry, else
    its preset's."""
    from .presets import get_preset

    geo = spec.geometry_of(int(lab["sample"][i]))
    cfg = get_preset(str(lab["preset"][i]))
    return tuple(int(lab[k][i]) if k in lab else int(geo.get(k, getattr(cfg, k)))
                 for k in ("teeth_pinion", "teeth_gear"))


_ROWS = ("X", "y", "sample", "speed_rps", "load_nm", "teeth")     # a spec's rows (training_set adds "spec")


def cache_key(spec, channel: str = "vertical", options: Optional[dict] = None) -> str:
    """The name of a spec's feature table in a cache folder: a hash of what sets it (the
    spec's JSON, the channel, the feature options and the feature names)."""
    import hashlib

    text = json.dumps({"spec": spec.to_json(), "channel": channel, "options": sorted((options or {}).items()),
                       "names": list(_names(options))}, sort_keys=True)
    return "features-" + hashlib.sha256(text.encode()).hexdigest()[:20] + ".npz"


def training_set(specs: Sequence, batch_size: int = 16, channel: str = "vertical", options: Optional[dict] = None,
                 log=None, cache=None) -> dict:
    """Features and classes of every valid sample of each spec (a `DatasetSpec`):
    {"X": (n, n_features), "y": (n,) class index, "sample", "spec" (index), "speed_rps",
    "load_nm", "teeth": (n, 2), "names"}. The spec's `channel` (default vertical) is used.
    cache: a folder of feature tables (`cache_key`): a spec's table is read from it when
    there, else computed and written (the features of a spec are deterministic: its draws
    are keyed by the spec's seed)."""
    from .datasets import DatasetSpec

    parts = []
    for si, spec in enumerate(specs):
        if not isinstance(spec, DatasetSpec):
            raise TypeError(f"specs[{si}] must be a DatasetSpec, got {type(spec).__name__}")
        path = None if cache is None else Path(cache) / cache_key(spec, channel, options)
        if path is not None and path.is_file():
            with np.load(path, allow_pickle=False) as z:
                part = {k: np.asarray(z[k]) for k in _ROWS}
            if log is not None:
                log(f"spec {si}: {len(part['y'])} samples from {path}")
        else:
            part = _spec_rows(spec, batch_size, channel, options, log, si)
            if path is not None:
                from ._io import write_npz

                path.parent.mkdir(parents=True, exist_ok=True)
                write_npz(path, **part)
        part["spec"] = np.full(len(part["y"]), si)
        parts.append(part)
    out = {k: np.concatenate([p[k] for p in parts]) for k in _ROWS + ("spec",)}
    out["names"] = _names(options)
    return out


def _spec_rows(spec, batch_size, channel, options, log, si) -> dict:
    """The feature rows of one spec, streamed."""
    from .datasets import stream

    if channel not in spec.channels:
        raise ValueError(f"specs[{si}]: channel {channel!r} is not among the spec's channels {spec.channels}")
    if spec.faults is None:
        raise ValueError(f"specs[{si}] has no faults axis: every sample needs a class (add faults = [\"healthy\", ...])")
    c = spec.channels.index(channel)
    rows = {k: [] for k in _ROWS}
    for batch in stream(spec, batch_size):
        for i in range(len(batch["sample"])):
            zp, zg = _teeth(spec, batch, i)
            ft = str(batch["fault_type"][i])
            if ft not in FAULT_LABELS:
                raise ValueError(f"specs[{si}]: fault type {ft!r} has no class (classes: {', '.join(CLASSES)})")
            X = record_features(batch["signals"][i, c], spec.fs_hz, float(batch["speed_rps"][i]), zp, zg, options)
            rows["X"].append(X[0])
            rows["y"].append(CLASSES.index(FAULT_LABELS[ft]))
            rows["sample"].append(int(batch["sample"][i]))
            rows["speed_rps"].append(float(batch["speed_rps"][i]))
            rows["load_nm"].append(float(batch["load_nm"][i]))
            rows["teeth"].append((zp, zg))
        if log is not None:
            log(f"spec {si}: {len(rows['y'])} samples")
    X = np.asarray(rows["X"], np.float64).reshape(len(rows["y"]), len(_names(options)))
    return {**{k: np.asarray(v) for k, v in rows.items() if k != "X"}, "X": X,
            "teeth": np.asarray(rows["teeth"], np.int64).reshape(-1, 2)}


class FaultClassifier(eqx.Module):
    """Standardised features -> MLP -> class logits."""

    mlp: eqx.nn.MLP
    mean: jnp.ndarray
    scale: jnp.ndarray
    classes: tuple = eqx.field(static=True)
    names: tuple = eqx.field(static=True)
    options: tuple = eqx.field(static=True)          # feature options, as sorted (key, value) pairs
    inputs: tuple = eqx.field(static=True, default=())   # the features the MLP reads (() = all of names)

    @property
    def columns(self) -> np.ndarray:
        """The indices into `names` of the MLP's inputs."""
        return np.arange(len(self.names)) if not self.inputs else np.array([self.names.index(n) for n in self.inputs])

    def logits(self, X):
        """X: raw features (n, len(names)) (`record_features`) -> logits (n, n_classes)."""
        Z = transform_features(self.names, np.asarray(X))[:, self.columns]
        return jax.vmap(self.mlp)((jnp.asarray(Z) - self.mean) / self.scale)

    def predict_proba(self, X) -> np.ndarray:
        return np.asarray(jax.nn.softmax(self.logits(X), -1))

    def predict(self, X) -> np.ndarray:
        return np.argmax(self.predict_proba(X), -1)

    def save(self, path) -> None:
        """One .npz: the MLP's leaves, the scaler and a JSON header (classes, features,
        options, the MLP's shape)."""
        leaves = jax.tree_util.tree_leaves(eqx.filter(self.mlp, eqx.is_array))
        head = {"format": "gearjax.FaultClassifier/1", "classes": list(self.classes), "names": list(self.names),
                "options": dict(self.options), "inputs": list(self.inputs), "width": int(self.mlp.width_size), "depth": int(self.mlp.depth),
                "in": int(self.mlp.in_size), "out": int(self.mlp.out_size)}
        np.savez(path, header=np.asarray(json.dumps(head)), mean=np.asarray(self.mean), scale=np.asarray(self.scale),
                 **{f"leaf{i}": np.asarray(v) for i, v in enumerate(leaves)})

    @classmethod
    def load(cls, path) -> "FaultClassifier":
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"--model {p}: no such file")
        try:
            with np.load(p, allow_pickle=False) as z:
                head = json.loads(str(z["header"]))
                if head.get("format") != "gearjax.FaultClassifier/1":
                    raise ValueError
                mlp = _mlp(head["in"], head["out"], head["width"], head["depth"], jax.random.PRNGKey(0))
                n = len(jax.tree_util.tree_leaves(eqx.filter(mlp, eqx.is_array)))
                leaves = [jnp.asarray(z[f"leaf{i}"]) for i in range(n)]
                arrays, static = eqx.partition(mlp, eqx.is_array)
                mlp = eqx.combine(jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(arrays), leaves), static)
                return cls(mlp=mlp, mean=jnp.asarray(z["mean"]), scale=jnp.asarray(z["scale"]),
                           classes=tuple(head["classes"]), names=tuple(head["names"]),
                           options=tuple(sorted(head["options"].items())), inputs=tuple(head.get("inputs", ())))
        except (ValueError, KeyError, OSError):
            raise ValueError(f"--model {p}: not a gearjax classifier file (gearjax train-classifier writes one)") from None


def _mlp(n_in, n_out, width, depth, key):
    return eqx.nn.MLP(n_in, n_out, width, depth, activation=jax.nn.gelu, key=key)


def train(X, y, names: Sequence[str], options: Optional[dict] = None, *, width: int = 64, depth: int = 2,
          steps: int = 3000, learning_rate: float = 3e-3, weight_decay: float = 1e-3, seed: int = 0,
          inputs: Optional[Sequence[str]] = None) -> FaultClassifier:
    """Fit a `FaultClassifier` to raw features X (n, len(names)) and classes y (n,) (indices
    into `CLASSES`): full-batch AdamW on the class-balanced cross entropy, `steps` steps.
    inputs: the names the MLP reads (default: all)."""
    import optax

    X = np.asarray(X, np.float64)
    y = np.asarray(y, np.int64)
    if X.ndim != 2 or len(y) != len(X) or len(X) < 2:
        raise ValueError(f"X must be (n, n_features) and y (n,), n >= 2; got {X.shape} and {y.shape}")
    _checks.integer("width", width, 2, 4096)
    _checks.integer("depth", depth, 1, 16)
    _checks.integer("steps", steps, 1, 10**7)
    names = tuple(names)
    inputs = tuple(inputs) if inputs is not None else ()
    bad = [n for n in inputs if n not in names]
    if bad:
        raise ValueError(f"inputs: {', '.join(bad)} not among the feature names")
    cols = np.array([names.index(n) for n in inputs]) if inputs else np.arange(len(names))
    Z = transform_features(names, X)[:, cols]
    mean, scale = Z.mean(0), Z.std(0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    Zs = jnp.asarray((Z - mean) / scale)
    counts = np.bincount(y, minlength=len(CLASSES)).astype(float)
    w = jnp.asarray(np.where(counts > 0, len(y) / (np.maximum(counts, 1) * np.count_nonzero(counts)), 0.0))
    yj = jnp.asarray(y)
    mlp = _mlp(len(cols), len(CLASSES), width, depth, jax.random.PRNGKey(seed))
    params, static = eqx.partition(mlp, eqx.is_array)
    opt = optax.adamw(learning_rate, weight_decay=weight_decay)

    def loss(p):
        lp = jax.nn.log_softmax(jax.vmap(eqx.combine(p, static))(Zs), -1)
        return -jnp.sum(w[yj] * jnp.take_along_axis(lp, yj[:, None], -1)[:, 0]) / jnp.sum(w[yj])

    @jax.jit
    def run(p):
        def step(carry, _):
            p, s = carry
            g = jax.grad(loss)(p)
            upd, s = opt.update(g, s, p)
            return (optax.apply_updates(p, upd), s), None
        (p, _), _ = jax.lax.scan(step, (p, opt.init(p)), None, length=steps)
        return p

    mlp = eqx.combine(run(params), static)
    return FaultClassifier(mlp=mlp, mean=jnp.asarray(mean), scale=jnp.asarray(scale), classes=CLASSES,
                           names=names, options=tuple(sorted((options or {}).items())), inputs=inputs)
