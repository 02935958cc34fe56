"""Figures of the time-synchronous average (TSA) and the difference signal
(`gearjax.diagnostics`) over one revolution of a wheel, healthy beside faulty."""
from __future__ import annotations

import textwrap

import numpy as np
from matplotlib.figure import Figure

__all__ = ["rotate_revolution", "plot_tsa_difference"]

FAULT_COLOR = "tab:red"


def rotate_revolution(x, start_rev: float) -> np.ndarray:
    """A one-revolution periodic record whose first sample lies at wheel angle
    `start_rev` [rev] re-indexed so that sample i lies at angle i / len(x): an exact
    Fourier (fractional) circular shift."""
    a = np.asarray(x, np.float64)
    n = a.size
    k = np.fft.rfftfreq(n, 1.0 / n)
    return np.fft.irfft(np.fft.rfft(a) * np.exp(-2j * np.pi * k * (start_rev % 1.0)), n=n)


def plot_tsa_difference(tsa_healthy, tsa_faulty, mesh_order: int, *, fault_tooth=None, contact_ratio=None,
                        wheel: str = "gear", sidebands: int = 1, indicators=None, title: str | None = None,
                        units: str = "g") -> Figure:
    """2 x 2 panels over one revolution of the wheel (x: its angle [deg] from the
    engagement of its tooth 0; minor ticks at every tooth): the TSA (top) and the
    difference signal (TSA less its mesh harmonics and their +-`sidebands` orders;
    bottom), healthy (left) beside faulty (right), each row on one amplitude scale.
    `mesh_order`: the wheel's teeth. `fault_tooth`: the faulted tooth, marked (red line at
    360 tooth / z deg on every panel; with `contact_ratio`, its passage through the mesh
    shaded). `indicators`: ({...}, {...}) of healthy and faulty (`condition_indicators`),
    quoted in the difference panels' titles."""
    from ..diagnostics import difference_signal

    tsas = [np.asarray(tsa_healthy, np.float64), np.asarray(tsa_faulty, np.float64)]
    if tsas[0].ndim != 1 or tsas[0].shape != tsas[1].shape:
        raise ValueError("tsa_healthy and tsa_faulty must be 1-D arrays of one length")
    n = tsas[0].size
    z = int(mesh_order)
    ang = np.arange(n) * 360.0 / n
    diffs = [difference_signal(a, z, sidebands=sidebands) for a in tsas]
    fig = Figure(figsize=(11, 6), constrained_layout=True)
    axes = fig.subplots(2, 2, sharex=True)
    for row, sigs, what in ((0, tsas, "TSA"), (1, diffs, f"difference signal (mesh harmonics +-{sidebands} removed)")):
        lim = 1.08 * max(float(np.max(np.abs(s - s.mean()))) for s in sigs) or 1.0
        for col, (s, state) in enumerate(zip(sigs, ("healthy", "faulty"))):
            ax = axes[row, col]
            ax.plot(ang, s - s.mean(), lw=0.7, color="k")
            ax.set_ylim(-lim, lim)
            ax.set_xlim(0.0, 360.0)
            ax.set_xticks(np.arange(0, 361, 45))
            ax.set_xticks(np.arange(z + 1) * 360.0 / z, minor=True)
            ax.grid(alpha=0.25)
            head = f"{state}: {what}"
            if row == 1 and indicators is not None:
                ind = indicators[col]
                head += f"\nRMS {ind['rms']:.3g} {units}, FM4 (kurtosis) {ind['fm4']:.3g}, FM0 {ind['fm0']:.3g}"
            ax.set_title(head, fontsize=8)
            if fault_tooth is not None:
                a0 = 360.0 * int(fault_tooth) / z
                ax.axvline(a0, color=FAULT_COLOR, lw=1.0, ls="-", zorder=1,
                           label=f"{wheel} tooth {int(fault_tooth)} engages ({a0:.4g} deg)")
                if contact_ratio is not None:
                    ax.axvspan(a0, a0 + 360.0 * float(contact_ratio) / z, color=FAULT_COLOR, alpha=0.08, lw=0,
                               label="its passage through the mesh")
            if col == 0:
                ax.set_ylabel(f"{'TSA' if row == 0 else 'difference'} ({units})")
            if row == 1:
                ax.set_xlabel(f"{wheel} angle from tooth 0's engagement (deg; minor ticks: teeth)")
    if fault_tooth is not None:
        axes[0, 1].legend(loc="lower right", fontsize="x-small", framealpha=0.9)
    if title:
        fig.suptitle("\n".join(textwrap.wrap(title, 130)), fontsize=10)
    return fig
