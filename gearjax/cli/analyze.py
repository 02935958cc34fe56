"""`gearjax analyze FILE`: RMS, speed and mesh-order amplitudes of a PHM09 run (.zip or
.txt) or of a gearjax signal file (.npz from `gearjax simulate --out`) or dataset store
(.zarr), with an optional order-spectrum figure (Fig. 16 style).

Simulated signals (.npz, stores) also get the condition indicators of
`gearjax.diagnostics` per draw / sample and channel: the time-synchronous average over
the revolutions of the first stage's pinion (mesh order z_p) and of its gear (z_g), the
difference signal (mesh harmonics and their first sidebands removed) and its RMS,
kurtosis, FM0, FM4 and envelope RMS / kurtosis (`--no-indicators` skips them)."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from .app import JsonOpt, echo_json, app
from .paths import check_outputs


def _phm09(path: Path, plot: Optional[Path]) -> dict:
    from .. import signals as S
    from ..data import phm09

    ds = phm09.load_run(path)
    rows = phm09.summarise_run(ds)
    out = {"file": str(path), "kind": "phm09", "fs_hz": float(ds.attrs["fs_hz"]),
           "measured_input_speed_hz": float(ds.attrs["measured_input_speed_hz"]),
           "nominal_speed_hz": ds.attrs["nominal_speed_hz"], "load_label": ds.attrs["load_label"],
           "channels": {r["channel"]: {k: v for k, v in r.items() if k == "rms_g" or k.startswith("amp_")}
                        for r in rows}}
    if plot is not None:
        r = S.angular_resample(ds["input"].values, ds.attrs["fs_hz"], tach=ds["tach"].values,
                               pulses_per_rev=int(ds.attrs["pulses_per_rev"]), samples_per_rev=1024)
        _plot(r.x, 1024, [8, 16, 24, 32, 40, 48], (1.0, 0.2), plot, f"{path.name}: input accelerometer",
              ds["input"].values, float(ds.attrs["fs_hz"]), float(ds.attrs["measured_input_speed_hz"]))
        out["plot"] = str(plot)
    return out


def _indicators(x, fs: float, speed_rps: float, teeth) -> dict:
    """{"pinion": {...}, "gear": {...}} condition indicators of one signal (module doc);
    a wheel whose record holds less than one revolution is left out."""
    from .. import diagnostics as D

    out = {}
    if teeth is None:
        return out
    z_p, z_g = teeth
    for wheel, mo, ratio in (("pinion", z_p, 1.0), ("gear", z_g, z_p / z_g)):
        if len(x) / fs * speed_rps * ratio < 1.0:
            continue
        ind = D.condition_indicators(x, fs, mo, speed_rps=speed_rps, shaft_ratio=ratio)
        out[wheel] = {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in ind.items()}
    return out


def _simulated(channels: dict, fs: float, speed_rps: float, mesh_orders, plot, title, teeth=None,
               all_draws: Optional[dict] = None) -> dict:
    from .. import signals as S

    out = {}
    first = None
    for name, x in channels.items():
        if first is None:
            first_x = np.asarray(x, dtype=np.float64)
        x = np.asarray(x, dtype=np.float64)
        r = S.angular_resample(x, fs, speed_rps=speed_rps, samples_per_rev=512)
        o, a = S.order_spectrum(r.x, 512)
        amp = {f"amp_o{k}": float(a[int(np.argmin(np.abs(o - k)))]) for k in mesh_orders}
        out[name] = {"rms_g": S.rms(x), **amp}
        if teeth is not None:
            draws = (all_draws or {}).get(name)
            if draws is None:
                out[name]["indicators"] = _indicators(x, fs, speed_rps, teeth)
            else:
                per = [_indicators(np.asarray(d, np.float64), fs, speed_rps, teeth) for d in draws]
                out[name]["indicators"] = per[0]
                out[name]["indicators_per_draw"] = per
        if first is None:
            first = r.x
    if plot is not None and first is not None:
        _plot(first, 512, mesh_orders, 1.0, plot, title, first_x, fs, speed_rps)
    return out


def _plot(x_angle, spr, mesh_orders, spacing, path, title, x=None, fs=None, speed_rps=None):
    """The order spectrum (input-shaft orders, dB re 1 g) of the angle-domain signal x_angle
    (spr samples per revolution) with the mesh harmonics and their shaft-order sidebands
    marked (averaged over segments of a few revolutions when the record is long:
    `gearjax.signals.averaged_order_spectrum`); with the signal x [g] at fs [Hz] and the input speed [rps],
    below it its Welch PSD (dB/Hz) with the mesh frequencies and the first harmonics."""
    import math

    from matplotlib.figure import Figure

    from .. import signals as S
    from .._io import save_figure
    from ..plots.signals import plot_order_spectrum, plot_psd

    n_rev = len(x_angle) // spr
    step = min(np.atleast_1d(spacing))
    revs = max(4, math.ceil(2.0 / step))           # resolution: half the finest sideband spacing
    if n_rev >= 3 * revs:
        o, a = S.averaged_order_spectrum(x_angle, spr, revs)
        how = f"mean of {revs}-revolution segments (Hann) over {n_rev} revolutions"
    else:
        o, a = S.order_spectrum(x_angle, spr)
        how = f"{n_rev} revolutions"
    psd = x is not None
    fig = Figure(figsize=(10, 7.5 if psd else 4.2), constrained_layout=True)
    axes = fig.subplots(2 if psd else 1, 1, squeeze=False)[:, 0]
    plot_order_spectrum(o, a, mesh_orders, spacing, ax=axes[0], order_range=(0, 1.3 * max(mesh_orders)),
                        db=True, title=f"{title}: order spectrum ({how})", n_sidebands=2)
    if psd:
        m = sorted(mesh_orders)
        base = [v for i, v in enumerate(m) if not any(np.isclose(v / u, round(v / u)) for u in m[:i])]
        f, p = S.welch_psd(np.asarray(x, np.float64), fs, nperseg=min(8192, len(x)))
        n_h = min(30, int(fs / 2 / (base[0] * speed_rps)))
        plot_psd(f, p, ax=axes[1], mesh_hz=[b * speed_rps for b in base], n_harmonics=n_h, freq_range=(0.0, fs / 2),
                 title=f"{title}: Welch PSD ({min(8192, len(x))} points; the first {n_h} mesh harmonics marked)")
    save_figure(fig, path)


@app.command()
def analyze(file: Path = typer.Argument(..., help="PHM09 run (.zip/.txt), simulated .npz, or .zarr store."),
            plot: Optional[Path] = typer.Option(None, "--plot", help="Order spectrum (PNG)."),
            sample: int = typer.Option(0, "--sample", help="Sample of a store to analyse."),
            all_samples: bool = typer.Option(False, "--all-samples",
                                             help="Condition indicators of every (valid) sample of a store."),
            indicators: bool = typer.Option(True, "--indicators/--no-indicators",
                                            help="Condition indicators (TSA, difference signal, FM0, FM4, "
                                                 "envelope) of simulated signals."),
            as_json: bool = JsonOpt):
    """Signal analysis: RMS, measured speed, mesh-order amplitudes, order spectrum."""
    file = Path(file)
    if not file.exists():
        raise ValueError(f"FILE {file}: not found")
    check_outputs([("--plot", plot, "figure")], [("FILE", file)])
    suffix = file.suffix.lower()
    if suffix in (".zip", ".txt"):
        reader = lambda: _phm09(file, plot)
    elif suffix == ".npz":
        reader = lambda: _npz(file, plot, indicators)
    elif suffix == ".zarr" or file.is_dir():
        reader = lambda: _store(file, sample, plot, indicators, all_samples)
    else:
        raise ValueError(f"FILE {file}: unknown format (expected .zip, .txt, .npz or .zarr)")
    try:
        out = reader()
    except ValueError as e:
        msg = str(e)
        if msg.startswith(f"{file}: "):                 # the store's own messages name it already
            msg = msg[len(f"{file}: "):]
        raise ValueError(msg if msg.startswith(("--", "FILE")) else f"FILE {file}: {msg}") from None
    if as_json:
        echo_json(out)
    else:
        for name, c in out["channels"].items():
            typer.echo(f"{name}: RMS {c['rms_g']:.4g} g; " +
                       ", ".join(f"{k[4:]} {v:.3g}" for k, v in c.items() if k.startswith("amp_o")
                                 and "_" not in k[4:]))
            for wheel, ind in (c.get("indicators") or {}).items():
                typer.echo(f"  {wheel} TSA: " + ", ".join(
                    f"{k} {'-' if ind[k] is None else format(ind[k], '.4g')}"
                    for k in ("rms", "kurtosis", "fm0", "fm4", "envelope_rms", "envelope_kurtosis")))


def _npz(file: Path, plot: Optional[Path], indicators: bool = True) -> dict:
    """The first draw of a `gearjax simulate --out` signal file (indicators: every draw)."""
    import zipfile

    try:
        with np.load(file, allow_pickle=False) as z:
            if "meta" not in z:
                raise ValueError("not a gearjax signal file (no 'meta')")
            meta = json.loads(str(z["meta"]))
            every = {k: z[k] for k in z.files if k not in ("t", "meta")}
            chans = {k: v[0] for k, v in every.items()}
    except (zipfile.BadZipFile, OSError, EOFError, json.JSONDecodeError) as e:
        raise ValueError(f"not a readable .npz signal file ({type(e).__name__})") from None
    for key in ("speed_rps", "fs_hz"):
        if key not in meta:
            raise ValueError(f"{key} missing from its meta (not a gearjax signal file)")
    if not chans or any(np.ndim(v) != 1 for v in chans.values()):
        raise ValueError("no (draws, samples) channels (not a gearjax signal file)")
    preset, over = meta.get("preset", "khk"), meta.get("geometry_overrides") or {}
    teeth = _teeth(preset, over) if indicators else None
    accel = {k: v for k, v in chans.items() if not k.startswith(("speed_", "mesh_force_", "dte_", "tach"))}
    return {"file": str(file), "kind": "simulated", "speed_rps": meta["speed_rps"],
            "channels": _simulated(chans, meta["fs_hz"], meta["speed_rps"], _mesh_orders(preset, over),
                                   plot, f"{file.name}: simulated", teeth,
                                   {k: every[k] for k in accel} if teeth is not None else None)}


def _store(file: Path, sample: int, plot: Optional[Path], indicators: bool = True,
           all_samples: bool = False) -> dict:
    """One sample of a dataset store (checked chunk; an invalid draw is refused); with
    all_samples, the indicators of every valid sample too (`samples`)."""
    from .._checks import integer
    from ..datasets import open_dataset

    ds = open_dataset(file)
    integer("--sample", sample, 0, ds.sizes["sample"] - 1)
    if all_samples and not indicators:
        raise ValueError("--all-samples needs the indicators (drop --no-indicators)")
    s = ds.isel(sample=sample)
    if not bool(s["valid"].values):
        raise ValueError(f"--sample = {sample}: an invalid draw (diverged or forced; its signals are NaN)")
    chans = {str(c): s["signals"].sel(channel=c).values for c in ds["channel"].values}
    speed = float(s["speed_rps"].values)
    fs = float(ds.attrs["fs_hz"])
    preset = str(s["preset"].values)
    teeth = _teeth(preset) if indicators else None
    out = {"file": str(file), "kind": "store", "sample": sample, "speed_rps": speed, "valid": True,
           "channels": _simulated(chans, fs, speed, _mesh_orders(preset), plot, f"{file.name} sample {sample}", teeth)}
    if all_samples:
        rows = []
        for i in range(ds.sizes["sample"]):
            si = ds.isel(sample=i)
            if not bool(si["valid"].values):
                rows.append({"sample": i, "valid": False})
                continue
            sp = float(si["speed_rps"].values)
            tz = _teeth(str(si["preset"].values))
            rows.append({"sample": i, "valid": True, "speed_rps": sp,
                         "indicators": {str(c): _indicators(np.asarray(si["signals"].sel(channel=c).values,
                                                                       np.float64), fs, sp, tz)
                                        for c in ds["channel"].values}})
        out["samples"] = rows
    return out


def _teeth(preset: str, overrides: Optional[dict] = None):
    """(z_p, z_g) of the first stage of a preset with the simulation's overrides (None if
    the preset cannot be built)."""
    from ..presets import get_train

    try:
        g = get_train(preset, **(overrides or {})).stages[0].geometry
    except (ValueError, TypeError):
        return None
    return int(g.teeth_pinion), int(g.teeth_gear)


def _mesh_orders(preset: str, overrides: Optional[dict] = None):
    """Input-shaft orders of the mesh harmonics of a preset, with the geometry overrides a
    simulation used (for tables and plots)."""
    from ..presets import get_train

    try:
        train = get_train(preset, **(overrides or {}))
    except (ValueError, TypeError):
        return [16, 32, 48]
    z1 = train.stages[0].geometry.teeth_pinion
    orders = [z1 * k for k in (1, 2, 3)]
    if len(train.stages) == 2:
        g = train.stages[0].geometry
        z2 = train.stages[1].geometry.teeth_pinion * g.teeth_pinion / g.teeth_gear
        orders = sorted(set(orders) | {z2 * k for k in (1, 2, 3)})
    return [float(o) for o in orders]
