"""`gearjax train-classifier` and `gearjax classify`: a fault classifier trained on
gearjax's streams alone (`gearjax.classifier`, docs/learning.md), applied to records from
anywhere.

classify's FILE: an .npz as `gearjax simulate --out` writes it (its `vertical` channel,
`meta` for fs_hz, speed_rps and the preset), a minimal .npz (`vertical` of shape (n,) or
(k, n), scalars `fs_hz` and `speed_rps`; any sampling rate; other arrays ignored), or a
dataset store (.zarr: every sample, its speed from the labels). The tooth counts come from
--preset and the geometry options, else from the file's preset.
"""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import List, Optional

import numpy as np
import typer

from .app import CLIError, JsonOpt, app, echo_json, with_geometry_options
from .paths import check_outputs


def _load_specs(paths, flag):
    from ..datasets import load_spec

    out = []
    for p in paths:
        try:
            out.append(load_spec(p))
        except FileNotFoundError:
            raise CLIError(f"{flag} {p}: no such file") from None
        except ValueError as e:
            line = str(e).splitlines()[0] if str(e) else type(e).__name__
            raise CLIError(line if line.startswith(f"{flag} ") else f"{flag} {p}: {line}") from None
    return out


def _accuracy(model, X, y) -> dict:
    from ..classifier import CLASSES

    pred = model.predict(X) if len(X) else np.zeros(0, int)
    per = {}
    for c, name in enumerate(CLASSES):
        sel = y == c
        if sel.any():
            per[name] = {"n": int(sel.sum()), "accuracy": float(np.mean(pred[sel] == c)),
                         "fault_detected": float(np.mean((pred[sel] != 0) == (c != 0)))}
    conf = np.zeros((len(CLASSES), len(CLASSES)), int)
    for a, b in zip(y, pred):
        conf[a, b] += 1
    return {"n": int(len(y)), "accuracy": float(np.mean(pred == y)) if len(y) else None, "per_class": per,
            "confusion": conf.tolist()}


@app.command("train-classifier")
def train_classifier(spec: List[Path] = typer.Option(..., "--spec", help="Training spec(s) (TOML), each with a faults axis."),
                     out: Path = typer.Option(..., "--out", help="Model file to write (.npz)."),
                     test_spec: List[str] = typer.Option([], "--test-spec",
                                                         help="NAME=SPEC.toml: a held-out spec reported by name "
                                                              "(speeds, loads or tooth counts outside the training); "
                                                              "the specs of one NAME are pooled."),
                     holdout: float = typer.Option(0.25, "--holdout", help="Share of the training draws held out [0, 0.9]."),
                     steps: int = typer.Option(3000, "--steps", help="Optimiser steps (full batch)."),
                     width: int = typer.Option(64, "--width", help="The MLP's hidden width."),
                     depth: int = typer.Option(2, "--depth", help="The MLP's hidden layers."),
                     weight_decay: float = typer.Option(1e-3, "--weight-decay", help="AdamW's weight decay [0, 1]."),
                     exclude: List[str] = typer.Option([], "--exclude", help="PREFIX: the features whose names start "
                                                                         "with it are not the MLP's inputs "
                                                                         "(e.g. spectrum_)."),
                     seed: int = typer.Option(0, "--seed", help="Seed of the hold-out split and the weights."),
                     band: Optional[float] = typer.Option(None, "--band-mesh-orders",
                                                          help="The features' band [mesh orders] (default: "
                                                               "classifier.FEATURE_OPTIONS, 16)."),
                     floor: Optional[float] = typer.Option(None, "--floor",
                                                           help="The difference signal's floor, a share of the "
                                                                "TSA's RMS [0, 1] (default 0.1)."),
                     features_cache: Optional[Path] = typer.Option(
                         None, "--features-cache", help="Folder of the specs' feature tables: read when there, else "
                                                        "computed and written (classifier.cache_key)."),
                     json_out: bool = JsonOpt):
    """Train the fault classifier on streamed specs and report per-class accuracy on held-out draws and specs."""
    from .. import _checks
    from ..classifier import CLASSES, FEATURE_OPTIONS, train, training_set

    h = _checks.number("--holdout", holdout, 0.0, 0.9)
    options = dict(FEATURE_OPTIONS)
    if band is not None:
        options["band_mesh_orders"] = _checks.number("--band-mesh-orders", band, 3.5, 20.0, unit="mesh orders")
    if floor is not None:
        options["floor"] = _checks.number("--floor", floor, 0.0, 1.0)
    _checks.integer("--steps", steps, 1, 10**7)
    _checks.integer("--seed", seed, 0, None)
    _checks.integer("--width", width, 2, 4096)
    _checks.integer("--depth", depth, 1, 16)
    _checks.number("--weight-decay", weight_decay, 0.0, 1.0)
    from ..features import feature_names

    names = feature_names(**{k: v for k, v in FEATURE_OPTIONS.items() if k in ("bin_width", "max_mesh_order")})
    inputs = [n for n in names if not any(n.startswith(e) for e in exclude)]
    for e in exclude:
        if not any(n.startswith(e) for n in names):
            raise CLIError(f"--exclude {e}: no feature name starts with it (names: pinion_*, gear_*, record_*, spectrum_bNN)")
    if not inputs:
        raise CLIError("--exclude: every feature is excluded")
    tests = []
    for t in test_spec:
        if "=" not in t or not t.split("=", 1)[0]:
            raise CLIError(f"--test-spec {t}: give NAME=SPEC.toml")
        tests.append(tuple(t.split("=", 1)))
    check_outputs([("--out", out, "npz")], [("--spec", p) for p in spec] + [("--test-spec", p) for _, p in tests])
    specs = _load_specs(spec, "--spec")
    test_specs = [(n, s) for (n, _), s in zip(tests, _load_specs([p for _, p in tests], "--test-spec"))]
    t0 = time.perf_counter()
    log = None if json_out else (lambda m: typer.echo(m, err=True))
    data = training_set(specs, options=options, log=log, cache=features_cache)
    t_data = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    n = len(data["y"])
    held = rng.random(n) < h
    t1 = time.perf_counter()
    model = train(data["X"][~held], data["y"][~held], data["names"], options, steps=steps, seed=seed, width=width,
                  depth=depth, weight_decay=weight_decay, inputs=inputs if exclude else None)
    t_train = time.perf_counter() - t1
    report = {"classes": list(CLASSES), "samples": n, "trained_on": int((~held).sum()),
              "train": _accuracy(model, data["X"][~held], data["y"][~held]),
              "held_out_draws": _accuracy(model, data["X"][held], data["y"][held])}
    for name in dict.fromkeys(n for n, _ in test_specs):          # specs of one NAME are pooled
        d = training_set([s for n, s in test_specs if n == name], options=options, log=log, cache=features_cache)
        report[f"held_out_{name}"] = _accuracy(model, d["X"], d["y"])
    model.save(out)
    report.update(model=str(out), model_bytes=out.stat().st_size, data_s=t_data, train_s=t_train,
                  total_s=time.perf_counter() - t0, specs=[str(p) for p in spec],
                  test_specs={n: [p for m, p in tests if m == n] for n, _ in tests})
    if json_out:
        echo_json(report)
        return
    for k, v in report.items():
        if isinstance(v, dict) and "per_class" in v:
            per = ", ".join(f"{c} {r['accuracy']:.2f}" for c, r in v["per_class"].items())
            typer.echo(f"{k}: accuracy {v['accuracy']:.3f} over {v['n']} ({per})")
    typer.echo(f"model {out} ({report['model_bytes']} bytes); features {t_data:.0f} s, training {t_train:.0f} s")


def _records(path: Path):
    """(x (k, n), fs_hz, speed_rps (k,), presets (k,) or None, valid (k,)) of a FILE (module doc)."""
    if path.suffix == ".zarr" or path.is_dir():
        from ..datasets import open_dataset

        ds = open_dataset(path)
        names = [str(c) for c in ds["channel"].values]
        if "vertical" not in names:
            raise CLIError(f"FILE {path}: the store has no 'vertical' channel (it has {', '.join(names)})")
        x = np.asarray(ds["signals"].values[:, names.index("vertical")], np.float64)
        spec = json.loads(ds.attrs["spec_json"])
        return (x, float(spec["fs_hz"]), np.asarray(ds["speed_rps"].values, np.float64),
                [str(p) for p in ds["preset"].values], np.asarray(ds["valid"].values, bool))
    if path.suffix != ".npz":
        raise CLIError(f"FILE {path}: not an .npz or a dataset store (.zarr)")
    if not path.is_file():
        raise CLIError(f"FILE {path}: no such file")
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        raise CLIError(f"FILE {path}: not a readable .npz") from None
    with z:
        if "vertical" not in z.files:
            raise CLIError(f"FILE {path}: no 'vertical' array (give the vertical acceleration, shape (n,) or (k, n))")
        x = np.atleast_2d(np.asarray(z["vertical"], np.float64))
        meta = json.loads(str(z["meta"])) if "meta" in z.files else {}
        fs = float(z["fs_hz"]) if "fs_hz" in z.files else meta.get("fs_hz")
        sp = float(z["speed_rps"]) if "speed_rps" in z.files else meta.get("speed_rps")
        preset = meta.get("preset")
    if x.ndim != 2 or not np.all(np.isfinite(x)):
        raise CLIError(f"FILE {path}: 'vertical' must be finite, of shape (n,) or (k, n); got {x.shape}")
    if fs is None or sp is None:
        raise CLIError(f"FILE {path}: no fs_hz / speed_rps (scalars in the file or its meta; or give --fs, --speed-rps)")
    return x, float(fs), np.full(len(x), float(sp)), None if preset is None else [preset] * len(x), np.ones(len(x), bool)


@app.command("classify")
@with_geometry_options
def classify(files: List[Path] = typer.Argument(..., help="Records: .npz (simulate --out, or minimal) or stores."),
             model: Path = typer.Option(..., "--model", help="A model written by gearjax train-classifier."),
             preset: Optional[str] = typer.Option(None, "--preset", help="Preset giving the tooth counts "
                                                  "(default: the file's preset)."),
             speed_rps: Optional[float] = typer.Option(None, "--speed-rps", help="Input-shaft speed [rps] (overrides the file's)."),
             fs_hz: Optional[float] = typer.Option(None, "--fs", help="Sampling rate [Hz] (overrides the file's)."),
             json_out: bool = JsonOpt, geometry=None):
    """Classify records with a trained fault classifier: class, probabilities, fault or not."""
    from .. import _checks
    from ..classifier import FaultClassifier, record_features
    from ..presets import get_preset

    if speed_rps is not None:
        _checks.number("--speed-rps", speed_rps, 0.0, 1e4, lo_open=True, unit="rps")
    if fs_hz is not None:
        _checks.number("--fs", fs_hz, 0.0, None, lo_open=True, unit="Hz")
    clf = FaultClassifier.load(model)
    over = {k: v for k, v in geometry.fields().items() if k in ("teeth_pinion", "teeth_gear")}
    loaded = [(f, _records(f)) for f in files]          # every file read and checked before any work
    rows, teeth = [], {}                                # teeth: preset name -> (z_p, z_g)
    for f, (x, fs_f, sp, file_presets, valid) in loaded:
        fs_r = fs_hz if fs_hz is not None else fs_f
        for i in range(len(x)):
            name = preset or (file_presets[i] if file_presets is not None else None)
            if name is None and len(over) < 2:
                raise CLIError(f"FILE {f}: no preset in the file: give --preset or --teeth-pinion and --teeth-gear")
            if not valid[i]:
                rows.append({"file": str(f), "record": i, "class": None, "probabilities": None, "fault": None,
                             "note": "invalid sample (NaN) in the store"})
                continue
            if name not in teeth:
                cfg = get_preset(name, **over) if name is not None else None
                teeth[name] = tuple(over.get(k, getattr(cfg, k, None)) for k in ("teeth_pinion", "teeth_gear"))
            zp, zg = teeth[name]
            s = speed_rps if speed_rps is not None else float(sp[i])
            X = record_features(x[i], fs_r, s, zp, zg, dict(clf.options))
            p = clf.predict_proba(X)[0]
            c = int(np.argmax(p))
            rows.append({"file": str(f), "record": i, "class": clf.classes[c],
                         "probabilities": {k: float(v) for k, v in zip(clf.classes, p)},
                         "fault": clf.classes[c] != "healthy"})
    if json_out:
        echo_json({"records": rows})
        return
    for r in rows:
        if r["class"] is None:
            typer.echo(f"{r['file']}[{r['record']}]: {r['note']}")
            continue
        top = ", ".join(f"{k} {v:.2f}" for k, v in sorted(r["probabilities"].items(), key=lambda kv: -kv[1])[:3])
        typer.echo(f"{r['file']}[{r['record']}]: {r['class']} ({'fault' if r['fault'] else 'no fault'}; {top})")
