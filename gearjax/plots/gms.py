"""Figures of the gear mesh stiffness. Functions return `matplotlib.figure.Figure`s
(built without pyplot, so importing gearjax never changes a notebook's backend);
save them with `gearjax._io.save_figure` (atomic)."""
from __future__ import annotations

import textwrap

import numpy as np
from matplotlib.figure import Figure

from .faults import with_fault_slices

__all__ = ["plot_gms", "plot_faulty_gms", "plot_gms_fault_zoom"]


def plot_gms(tau, k, title: str = "GMS", pairs=None) -> Figure:
    """GMS [N/m] over one mesh cycle (optionally with the single-pair contributions)."""
    fig = Figure(figsize=(7, 3.5), constrained_layout=True)
    ax = fig.subplots()
    if pairs is not None:
        for j, kp in enumerate(pairs):
            ax.plot(tau, np.asarray(kp) / 1e6, lw=0.8, ls="--", label=f"pair {j}")
    ax.plot(tau, np.asarray(k) / 1e6, "k", lw=1.5, label="total")
    ax.set_xlabel("mesh cycle fraction")
    ax.set_ylabel("stiffness [N/um]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return fig


def plot_faulty_gms(tau, k, healthy, title: str = "faulty GMS", slice_maps=None) -> Figure:
    """Faulty GMS [N/m] over the fault period against the healthy one, the mesh cycles
    where the faulted slices act shaded; with `slice_maps` (`fault_slice_maps`), below it
    the faulted slices of each faulted tooth (`gearjax.plots.faults.draw_fault_slices`)."""
    tau, k, healthy = (np.asarray(a) for a in (tau, k, healthy))
    fig, part = with_fault_slices(3.5, slice_maps)
    ax = part.subplots()
    ax.plot(tau, healthy / 1e6, color="0.6", lw=1.0, label="healthy")
    ax.plot(tau, k / 1e6, "k", lw=1.2, label="faulty")
    bad = np.abs(k - healthy) > 1e-6 * np.abs(healthy)
    if bad.any():
        ax.fill_between(tau, 0, np.max(healthy) / 1e6 * 1.05, where=bad, color="tab:red", alpha=0.15,
                        label="faulted slices in contact")
    ax.set_xlabel("mesh cycle")
    ax.set_ylabel("stiffness [N/um]")
    ax.set_title("\n".join(textwrap.wrap(title, 140)), fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    return fig


def plot_gms_fault_zoom(tau, k, healthy, zoom, title: str = "GMS, healthy and faulty", fault_label: str = "faulty"
                        ) -> Figure:
    """Two panels: (left) the healthy and faulty GMS [N/m] over the fault period (x: mesh
    cycles), the mesh cycles where they differ shaded; (right) the same over `zoom`
    (lo, hi) mesh cycles, around the faulted tooth's passage."""
    tau, k, healthy = (np.asarray(a, np.float64) for a in (tau, k, healthy))
    fig = Figure(figsize=(11, 3.6), constrained_layout=True)
    axes = fig.subplots(1, 2, gridspec_kw=dict(width_ratios=[2, 1]))
    bad = np.abs(k - healthy) > 1e-6 * np.abs(healthy)
    top = 1.05 * float(max(k.max(), healthy.max())) / 1e6
    for ax, rng in zip(axes, ((tau[0], tau[-1]), tuple(zoom))):
        ax.plot(tau, healthy / 1e6, color="0.55", lw=1.0, label="healthy")
        ax.plot(tau, k / 1e6, "k", lw=1.0, label=fault_label)
        if bad.any():
            ax.fill_between(tau, 0, top, where=bad, color="tab:red", alpha=0.15, lw=0, label="faulted tooth in contact")
        ax.set_xlim(*rng)
        ax.set_ylim(0.9 * float(min(k.min(), healthy.min())) / 1e6, top)
        ax.set_xlabel("mesh cycles")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("stiffness [N/um]")
    axes[0].set_title("over one revolution of the faulted wheel", fontsize=8)
    axes[1].set_title(f"mesh cycles {zoom[0]:.3g} to {zoom[1]:.3g}", fontsize=8)
    axes[1].legend(fontsize=7, loc="lower right")
    fig.suptitle("\n".join(textwrap.wrap(title, 140)), fontsize=9)
    return fig
