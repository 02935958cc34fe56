"""Figures (matplotlib `Figure`s, no pyplot) of measured/simulated gear-vibration signals.

Order-spectrum style follows Cohen et al., Nonlinear Dynamics (2024), Fig. 16:
blue solid lines at mesh harmonics, orange dashed at output-shaft sidebands,
grey dashed at input-shaft sidebands.
"""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_signal", "plot_order_spectrum", "plot_overlay", "plot_rms_vs_speed"]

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


def plot_order_spectrum(orders, amps, mesh_orders, sideband_spacing=(1.0, 0.2), ax=None, *,
                        n_sidebands: int = 3, order_range=None, log: bool = False,
                        label: str | None = None, title: str | None = None,
                        units: str = "g", color: str = "k"):
    """Order spectrum with mesh harmonics and sideband families marked.

    ``mesh_orders``: orders of the mesh harmonics to mark (e.g. [16, 32, 48]).
    ``sideband_spacing``: input-shaft spacing, or an (input, output) pair in the same
    orders as ``orders`` (for the PHM09 gearbox in input orders: (1.0, 0.2)); +-1..
    ``n_sidebands`` lines are drawn around every mesh harmonic.  Returns the Axes.
    """
    o = np.asarray(orders, dtype=np.float64)
    a = np.asarray(amps, dtype=np.float64)
    if o.shape != a.shape or o.ndim != 1:
        raise ValueError("orders and amps must be 1-D arrays of equal length")
    mesh = np.atleast_1d(np.asarray(mesh_orders, dtype=np.float64))
    sp_in, sp_out = _sideband_spacings(sideband_spacing)
    ax = _ax(ax)
    j = np.r_[-n_sidebands:0, 1:n_sidebands + 1]
    for k, (sp, col) in enumerate(((sp_out, OUTPUT_SB_COLOR), (sp_in, INPUT_SB_COLOR))):
        if sp is None:
            continue
        lines = (mesh[:, None] + j[None, :] * sp).ravel()
        name = "output-shaft sidebands" if col == OUTPUT_SB_COLOR else "input-shaft sidebands"
        for i, x in enumerate(lines):
            ax.axvline(x, color=col, ls="--", lw=0.8, zorder=1, label=name if i == 0 else None)
    for i, m in enumerate(mesh):
        ax.axvline(m, color=MESH_COLOR, lw=1.2, zorder=2, label="mesh harmonics" if i == 0 else None)
    ax.plot(o, a, color=color, lw=0.8, zorder=3, label=label)
    if order_range is None:
        order_range = (0.0, mesh.max() + (n_sidebands + 2) * (sp_in or 1.0))
    ax.set_xlim(*order_range)
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("order (cycles / rev)")
    ax.set_ylabel(f"amplitude ({units}, 0-peak)")
    if title:
        ax.set_title(title)
    ax.legend(loc="upper right", fontsize="small")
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


def plot_signal(t, channels: dict, fs, title: str = "signal") -> Figure:
    """Time signals [g] and their amplitude spectra, one row per channel."""
    n = len(channels)
    fig = Figure(figsize=(10, 2.4 * n), constrained_layout=True)
    axes = fig.subplots(n, 2, squeeze=False)
    for i, (name, x) in enumerate(channels.items()):
        x = np.asarray(x)
        axes[i, 0].plot(t, x, lw=0.5)
        axes[i, 0].set_ylabel(f"{name} [g]")
        spec = np.abs(np.fft.rfft(x - x.mean())) * 2 / len(x)
        f = np.fft.rfftfreq(len(x), 1 / fs)
        axes[i, 1].semilogy(f / 1e3, spec + 1e-12, lw=0.5)
        axes[i, 1].set_xlim(0, f[-1] / 1e3)
        axes[i, 1].set_ylabel("amplitude [g]")
    axes[-1, 0].set_xlabel("time [s]")
    axes[-1, 1].set_xlabel("frequency [kHz]")
    fig.suptitle(title)
    return fig
