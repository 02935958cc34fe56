"""Figures (matplotlib `Figure`s, no pyplot) of measured/simulated gear-vibration signals.

Order-spectrum style follows Cohen et al., Nonlinear Dynamics (2024), Fig. 16:
blue solid lines at mesh harmonics, orange dashed at output-shaft sidebands,
grey dashed at input-shaft sidebands.
"""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_signal", "plot_signal_comparison", "plot_order_spectrum", "plot_psd", "plot_spectrogram", "plot_overlay", "plot_rms_vs_speed"]

MESH_COLOR = "tab:blue"
OUTPUT_SB_COLOR = "tab:orange"
INPUT_SB_COLOR = "0.55"


def _ax(ax, figsize=(8, 4)):
    if ax is None:
        ax = Figure(figsize=figsize, constrained_layout=True).subplots()
    return ax


def _sideband_spacings(sideband_spacing):
    """(input, output) spacings in plotted orders from a float or a pair."""
    if sideband_spacing is None:
        return None, None
    if np.ndim(sideband_spacing) == 0:
        return float(sideband_spacing), None
    sp = list(sideband_spacing)
    if len(sp) != 2:
        raise ValueError("sideband_spacing must be a float or an (input, output) pair")
    return (None if sp[0] is None else float(sp[0])), (None if sp[1] is None else float(sp[1]))


def _db(a, ref: float = 1.0):
    """20 log10(a / ref) with a floor at 1e-300 (amplitudes)."""
    return 20.0 * np.log10(np.maximum(np.asarray(a, np.float64), 1e-300) / ref)


def plot_order_spectrum(orders, amps, mesh_orders, sideband_spacing=(1.0, 0.2), ax=None, *,
                        n_sidebands: int = 3, order_range=None, log: bool = False, db: bool = False,
                        dynamic_range_db: float = 80.0, label: str | None = None, title: str | None = None,
                        units: str = "g", color: str = "k", sideband_names=("input-shaft", "output-shaft"),
                        harmonic_labels: bool = True, stems: bool = False):
    """Order spectrum with mesh harmonics and sideband families marked.

    ``mesh_orders``: orders of the mesh harmonics to mark (e.g. [16, 32, 48]), each
    labelled at the top ("1x16", ...) when ``harmonic_labels``.
    ``sideband_spacing``: input-shaft spacing, or an (input, output) pair in the same
    orders as ``orders`` (for the PHM09 gearbox in input orders: (1.0, 0.2)); +-1..
    ``n_sidebands`` lines are drawn around every mesh harmonic (``sideband_names``:
    the two families' legend names). ``db``: amplitude in dB re 1 ``units`` (0-peak),
    the axis spanning ``dynamic_range_db`` below the highest peak in range; ``log``: a
    log amplitude axis. ``stems``: one stem per bin (a line spectrum, e.g. of a TSA:
    integer orders only) instead of a curve. Returns the Axes.
    """
    o = np.asarray(orders, dtype=np.float64)
    a = np.asarray(amps, dtype=np.float64)
    if o.shape != a.shape or o.ndim != 1:
        raise ValueError("orders and amps must be 1-D arrays of equal length")
    mesh = np.atleast_1d(np.asarray(mesh_orders, dtype=np.float64))
    sp_in, sp_out = _sideband_spacings(sideband_spacing)
    ax = _ax(ax)
    j = np.r_[-n_sidebands:0, 1:n_sidebands + 1]
    for sp, col, name in ((sp_out, OUTPUT_SB_COLOR, sideband_names[1]), (sp_in, INPUT_SB_COLOR, sideband_names[0])):
        if sp is None:
            continue
        lines = (mesh[:, None] + j[None, :] * sp).ravel()
        for i, x in enumerate(lines):
            ax.axvline(x, color=col, ls="--", lw=0.7, alpha=0.8, zorder=1,
                       label=f"{name} sidebands" if i == 0 else None)
    for i, m in enumerate(mesh):
        ax.axvline(m, color=MESH_COLOR, lw=1.2, zorder=2, label="mesh harmonics" if i == 0 else None)
    if order_range is None:
        order_range = (0.0, mesh.max() + (n_sidebands + 2) * (sp_in or 1.0))
    y = _db(a) if db else a
    pos = o > 0 if db else np.ones(o.shape, bool)          # dB: the mean (order 0, removed) left out
    ax.set_xlim(*order_range)
    sel = (o >= order_range[0]) & (o <= order_range[1]) & (o > 0)
    if db and sel.any():
        top = float(np.max(y[sel]))
        ax.set_ylim(max(float(np.min(y[sel])) - 5.0, top - dynamic_range_db), top + 8.0)
    elif log:
        ax.set_yscale("log")
    if stems:                                              # a line spectrum: one stem per order
        ax.vlines(o[pos & sel], ax.get_ylim()[0] if (db or log) else 0.0, y[pos & sel], color=color, lw=1.0,
                  zorder=3)
        ax.plot(o[pos & sel], y[pos & sel], ls="none", marker="o", ms=2.0, color=color, zorder=3, label=label)
    else:
        ax.plot(o[pos], y[pos], color=color, lw=0.8, zorder=3, label=label)
    if harmonic_labels:
        tr = ax.get_xaxis_transform()
        for m in mesh[(mesh >= order_range[0]) & (mesh <= order_range[1])]:
            h = m / mesh[0]
            txt = f"{h:g}x{mesh[0]:g}" if np.isclose(h, round(h)) and h > 1 else f"{m:g}"
            ax.text(m, 0.99, txt, transform=tr, ha="center", va="top", fontsize=7, color=MESH_COLOR,
                    bbox=dict(fc="white", ec="none", pad=0.5, alpha=0.8), zorder=4)
    ax.set_xlabel("order (cycles / rev)")
    ax.set_ylabel(f"amplitude (dB re 1 {units}, 0-peak)" if db else f"amplitude ({units}, 0-peak)")
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(loc="best", fontsize="x-small", framealpha=0.9)
    return ax


def plot_psd(f_hz, psd, ax=None, *, mesh_hz=None, n_harmonics: int = 8, freq_range=None,
             dynamic_range_db: float = 90.0, label: str | None = None, color: str = "k",
             title: str | None = None, units: str = "g"):
    """Welch PSD (`gearjax.signals.welch_psd`) in dB re 1 units^2/Hz versus frequency
    [kHz], the mesh frequency ``mesh_hz`` [Hz] (a number, or several for a train) and its
    harmonics 1..``n_harmonics`` marked (blue lines; "f_m", "2f_m", ... at the top: the
    first five and every fifth); default range 0 .. (n_harmonics + 0.5) x the lowest mesh
    frequency. Returns the Axes."""
    f = np.asarray(f_hz, np.float64)
    p = np.asarray(psd, np.float64)
    if f.shape != p.shape or f.ndim != 1:
        raise ValueError("f_hz and psd must be 1-D arrays of equal length")
    ax = _ax(ax)
    meshes = [] if mesh_hz is None else [float(m) for m in np.atleast_1d(mesh_hz)]
    if freq_range is None:
        hi = (n_harmonics + 0.5) * min(meshes) if meshes else f[-1]
        freq_range = (0.0, min(hi, f[-1]))
    y = 10.0 * np.log10(np.maximum(p, 1e-300))
    ax.plot(f / 1e3, y, color=color, lw=0.9, zorder=3, label=label)
    tr = ax.get_xaxis_transform()
    for s, m in enumerate(meshes):
        last = -np.inf
        for h in range(1, n_harmonics + 1):
            if h * m > freq_range[1]:
                break
            ax.axvline(h * m / 1e3, color=MESH_COLOR, lw=0.9, alpha=0.7, zorder=1,
                       label=(f"mesh frequency {m:.4g} Hz and harmonics" if h == 1 else None))
            name = ("f_m" if h == 1 else f"{h}f_m") + (f"{s + 1}" if len(meshes) > 1 else "")
            if (h > 5 and h % 5) or h * m - last < 0.05 * (freq_range[1] - freq_range[0]):
                continue                  # labels: the first five and every fifth, 5 % of the axis apart
            last = h * m
            ax.text(h * m / 1e3, 0.99, name, transform=tr, ha="center", va="top", fontsize=7,
                    color=MESH_COLOR, bbox=dict(fc="white", ec="none", pad=0.5, alpha=0.8), zorder=4)
    ax.set_xlim(freq_range[0] / 1e3, freq_range[1] / 1e3)
    ys = [np.asarray(ln.get_ydata(), np.float64) for ln in ax.get_lines() if len(ln.get_xdata()) > 2]
    xs = [np.asarray(ln.get_xdata(), np.float64) * 1e3 for ln in ax.get_lines() if len(ln.get_xdata()) > 2]
    vals = np.concatenate([yy[(xx >= freq_range[0]) & (xx <= freq_range[1]) & (xx > 0)] for xx, yy in zip(xs, ys)])
    if vals.size:                 # every curve drawn on ax (overlays) inside the axis
        top = float(np.max(vals))
        ax.set_ylim(max(float(np.min(vals)) - 5.0, top - dynamic_range_db), top + 10.0)
    ax.set_xlabel("frequency (kHz)")
    ax.set_ylabel(f"PSD (dB re 1 {units}$^2$/Hz)")
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(loc="lower center", fontsize="x-small", framealpha=0.9)
    return ax


def plot_spectrogram(t, x, fs_hz, ax=None, *, speed_rps=None, track_orders=(), nperseg: int = 1024,
                     freq_max=None, dynamic_range_db: float = 70.0, title: str | None = None, units: str = "g"):
    """Spectrogram (Hann, 75 % overlap) in dB re 1 units^2/Hz over time [s] and frequency
    [kHz], for a run-up or coast-down; with ``speed_rps`` (the reference shaft's speed at
    each t) the order tracks f = order x speed(t) of ``track_orders`` (e.g. the mesh
    harmonics, in orders of that shaft) are drawn dashed and labelled. Returns the Axes."""
    from scipy import signal as sps

    t = np.asarray(t, np.float64)
    x = np.asarray(x, np.float64)
    if t.shape != x.shape or x.ndim != 1:
        raise ValueError("t and x must be 1-D arrays of equal length")
    nper = int(min(nperseg, x.size))
    f, tt, sxx = sps.spectrogram(x - x.mean(), fs=fs_hz, window="hann", nperseg=nper, noverlap=3 * nper // 4,
                                 scaling="density")
    ax = _ax(ax)
    fmax = f[-1] if freq_max is None else min(float(freq_max), f[-1])
    keep = f <= fmax
    z = 10.0 * np.log10(np.maximum(sxx[keep], 1e-300))
    top = float(z.max())
    im = ax.pcolormesh(t[0] + tt, f[keep] / 1e3, z, shading="nearest", cmap="viridis",
                       vmin=top - dynamic_range_db, vmax=top)
    ax.figure.colorbar(im, ax=ax, label=f"PSD (dB re 1 {units}$^2$/Hz)")
    ax.set_xlim(t[0] + tt[0], t[0] + tt[-1])
    if speed_rps is not None and len(track_orders):
        sp = np.broadcast_to(np.asarray(speed_rps, np.float64), t.shape)
        inside = (t >= t[0] + tt[0]) & (t <= t[0] + tt[-1])
        for o in track_orders:
            fo = o * sp
            if np.min(fo) > fmax:
                break
            ax.plot(t[inside], fo[inside] / 1e3, color="w", ls="--", lw=0.8)
            j = np.flatnonzero(inside & (fo <= fmax))
            if j.size:
                j = j[int(0.8 * (j.size - 1))]
                ax.text(t[j], fo[j] / 1e3, f"{o:g}", color="k", fontsize=7, ha="center", va="center",
                        bbox=dict(fc="white", ec="none", pad=0.6, alpha=0.85))
        title = (title + "; " if title else "") + "dashed: mesh-order tracks (order labelled)"
    ax.set_ylim(0, fmax / 1e3)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("frequency (kHz)")
    if title:
        ax.set_title(title, fontsize=9)
    return ax


def _xy(s, name):
    if isinstance(s, (tuple, list)) and len(s) == 2:
        x, y = (np.asarray(v, dtype=np.float64) for v in s)
    else:
        y = np.asarray(s, dtype=np.float64)
        x = np.arange(y.size, dtype=np.float64)
    if x.shape != y.shape or y.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array or an (x, y) pair of equal-length arrays")
    return x, y


def plot_overlay(sim, meas, ax=None, *, labels=("simulated", "measured"), xlabel: str = "sample",
                 ylabel: str = "acceleration (g)", title: str | None = None, log: bool = False):
    """Overlay a simulated and a measured curve; each a 1-D array or an (x, y) pair
    (e.g. ``(orders, amps)`` or ``(time_s, accel)``).  Returns the Axes."""
    xs, ys = _xy(sim, "sim")
    xm, ym = _xy(meas, "meas")
    ax = _ax(ax)
    ax.plot(xm, ym, color="k", lw=0.8, label=labels[1])
    ax.plot(xs, ys, color="tab:red", lw=0.8, alpha=0.8, label=labels[0])
    if log:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.legend(fontsize="small")
    return ax


def plot_rms_vs_speed(table, ax=None, *, channel: str = "input",
                      speed_col: str = "measured_input_speed_hz", title: str | None = None):
    """RMS (g) versus measured input speed (Hz) for both load labels, from the long
    table of ``gearjax/data/phm09_measured.csv`` (pandas DataFrame).  Returns the Axes."""
    need = {"channel", "load_label", speed_col, "rms_g"}
    missing = need - set(table.columns)
    if missing:
        raise ValueError(f"table lacks column(s) {sorted(missing)}")
    t = table[table["channel"] == channel]
    if t.empty:
        raise ValueError(f"no rows for channel {channel!r}")
    ax = _ax(ax, figsize=(5, 4))
    for (lab, g), mk in zip(t.groupby("load_label"), ("o", "s", "^", "v")):
        g = g.sort_values(speed_col)
        ax.plot(g[speed_col], g["rms_g"], marker=mk, ls="-", label=f'label "{lab}"')
    ax.set_xlabel("input shaft speed (Hz)")
    ax.set_ylabel(f"{channel} accelerometer RMS (g)")
    ax.set_title(title or f"PHM09 helical 1, {channel} channel")
    ax.legend(fontsize="small")
    return ax


def plot_signal(t, channels: dict, fs_hz, title: str = "signal", *, mesh_orders=None, speed_rps=None,
                units=None) -> Figure:
    """Time signals and their spectra, one row per channel: the signal, and its Welch PSD
    in dB/Hz with the mesh frequency and harmonics marked (or, when the speed varies by
    more than 2 %, a spectrogram with the mesh-order tracks); below, for the first
    acceleration channel at a steady speed, its order spectrum (input-shaft orders, dB)
    with the mesh harmonics and their +-1..3 shaft-order sidebands.

    mesh_orders: mesh orders of the input shaft (e.g. [20] for a 20-tooth pinion; one per
    stage); speed_rps: the input shaft's speed [rps], a number or one per sample (None:
    no marks, no order spectrum); units: {channel: unit} (default "g")."""
    from .. import signals as S

    t = np.asarray(t, np.float64)
    names = list(channels)
    units = units or {}
    sp = None if speed_rps is None else np.broadcast_to(np.asarray(speed_rps, np.float64), t.shape)
    steady = sp is not None and float(np.ptp(sp)) <= 0.02 * float(np.mean(sp))
    mesh = [] if mesh_orders is None else [float(m) for m in np.atleast_1d(mesh_orders)]
    spec_rows = [n for n in names if units.get(n, "g") == "g"]
    first = spec_rows[0] if spec_rows else None
    n_os = 1 if (steady and mesh and first is not None) else 0
    fig = Figure(figsize=(11, 2.6 * (len(names) + n_os) + 0.4), constrained_layout=True)
    grid = fig.add_gridspec(len(names) + n_os, 2)
    for i, name in enumerate(names):
        x = np.asarray(channels[name], np.float64)
        u = units.get(name, "g")
        ax = fig.add_subplot(grid[i, 0] if u == "g" else grid[i, :])
        ax.plot(t, x, lw=0.4, color="k")
        ax.set_ylabel(f"{name} ({u})")
        ax.set_xlabel("time (s)")
        ax.set_xlim(t[0], t[-1])
        if u != "g":
            continue
        ax2 = fig.add_subplot(grid[i, 1])
        if sp is None or steady:
            f, p = S.welch_psd(x, fs_hz, nperseg=min(4096, x.size))
            mhz = None if sp is None or not mesh else [m * float(np.mean(sp)) for m in mesh]
            plot_psd(f, p, ax=ax2, mesh_hz=mhz, title=f"{name}: Welch PSD", units=u)
        else:
            plot_spectrogram(t, x, fs_hz, ax=ax2, speed_rps=sp, track_orders=[k * mesh[0] for k in range(1, 9)]
                             if mesh else (), freq_max=min(fs_hz / 2, 8.5 * (mesh[0] if mesh else 0) * float(np.max(sp)))
                             if mesh else None, title=f"{name}: spectrogram (run-up)", units=u)
    if n_os:
        x = np.asarray(channels[first], np.float64)
        spr = 1 << int(np.ceil(np.log2(max(8 * max(mesh), fs_hz / float(np.mean(sp)), 256))))
        r = S.angular_resample(x, fs_hz, speed_rps=float(np.mean(sp)), samples_per_rev=spr, antialias=False)
        if r.n_rev >= 12:                          # a long record: mean over 4-revolution segments
            o, a = S.averaged_order_spectrum(r.x, spr, 4)
            how = f"mean of 4-revolution segments (Hann) over {r.n_rev} input-shaft revolutions"
        else:
            o, a = S.order_spectrum(r.x, spr)
            how = f"{r.n_rev} input-shaft revolutions"
        ax = fig.add_subplot(grid[len(names), :])
        plot_order_spectrum(o, a, sorted({m * k for m in mesh for k in (1, 2, 3)}), 1.0, ax=ax, db=True,
                            n_sidebands=3, order_range=(0.0, 3.5 * mesh[0]), sideband_names=("input-shaft", ""),
                            title=f"{first}: order spectrum ({how})", units="g")
    fig.suptitle(title, fontsize=10)
    return fig


def plot_signal_comparison(t, signals: dict, fs_hz, *, mesh_hz=None, marks=None, mark_label: str = "",
                           title: str | None = None, units: str = "g") -> Figure:
    """One row per signal of `signals` ({label: x}, e.g. healthy and faulty) on one
    amplitude scale, then their Welch PSDs overlaid (dB/Hz, `plot_psd`, mesh frequency
    `mesh_hz` [Hz] and harmonics marked). `marks`: {label: times [s]} drawn as red
    ticks on that row (e.g. the instants the faulted tooth engages; `mark_label`)."""
    from .. import signals as S

    t = np.asarray(t, np.float64)
    xs = {k: np.asarray(v, np.float64) for k, v in signals.items()}
    fig = Figure(figsize=(11, 2.0 * len(xs) + 3.2), constrained_layout=True)
    axes = fig.subplots(len(xs) + 1, 1, gridspec_kw=dict(height_ratios=[1.0] * len(xs) + [1.6]))
    lim = 1.05 * max(float(np.max(np.abs(x - x.mean()))) for x in xs.values())
    colors = ["k", "tab:red", "tab:blue", "tab:green"]
    for ax, (name, x), col in zip(axes, xs.items(), colors):
        ax.plot(t, x - x.mean(), lw=0.4, color=col)
        ax.set_ylim(-lim, lim)
        ax.set_xlim(t[0], t[-1])
        ax.set_ylabel(f"{name} ({units})")
        ax.set_title(f"{name}: RMS {S.rms(x):.4g} {units}", fontsize=8, loc="left")
        for i, tm in enumerate((marks or {}).get(name, ())):
            ax.axvline(tm, color="tab:red", lw=0.8, alpha=0.6, ls=":", label=mark_label if i == 0 else None)
        if (marks or {}).get(name) is not None and mark_label:
            ax.legend(loc="upper right", fontsize="x-small")
    axes[len(xs) - 1].set_xlabel("time (s)")
    for (name, x), col in zip(xs.items(), colors):
        f, p = S.welch_psd(x, fs_hz, nperseg=min(4096, x.size))
        first = name == next(iter(xs))
        plot_psd(f, p, ax=axes[-1], mesh_hz=mesh_hz if first else None, n_harmonics=int(fs_hz / 2 / mesh_hz)
                 if mesh_hz else 8, freq_range=(0.0, fs_hz / 2), label=name, color=col, units=units,
                 title=f"Welch PSD (Hann, {min(4096, x.size)} points)")
    if title:
        fig.suptitle(title, fontsize=10)
    return fig
