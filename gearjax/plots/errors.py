"""Figure of the per-slice profile errors over a mesh cycle (paper Fig. 10)."""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_error_map"]


def plot_error_map(error_map, *, title: str | None = None, cmap: str = "viridis") -> Figure:
    """Two colormaps (pinion, gear) of the slice errors [um] of one tooth pair versus the
    mesh cycle (x: mesh periods since engagement) and the axial slice position (y, mm),
    blank where a slice is out of contact.

    error_map: `gearjax.mesh.excitation.ErrorMap` (from `per_slice_error_map`).
    """
    x = np.asarray(error_map.mesh_periods)
    y = np.asarray(error_map.z_mm)
    fig = Figure(figsize=(10, 4), constrained_layout=True)
    axes = fig.subplots(1, 2, sharey=True)
    for ax, e, name in zip(axes, (error_map.e_pinion, error_map.e_gear), ("pinion", "gear")):
        data = np.ma.masked_invalid(np.asarray(e).T * 1e6)
        im = ax.pcolormesh(x, y, data, shading="nearest", cmap=cmap)
        fig.colorbar(im, ax=ax, label=f"{name} profile error [um]")
        ax.set_xlabel("mesh cycle since engagement [mesh periods]")
        ax.set_title(f"({'a' if name == 'pinion' else 'b'}) {name}")
    axes[0].set_ylabel("axial slice position from leading face [mm]")
    if title:
        fig.suptitle(title)
    return fig
