"""`gearjax gms`: gear mesh stiffness over one mesh cycle (CSV, figure, JSON)."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from .. import _checks
from .paths import check_outputs
from .app import GeometryOverrides, JsonOpt, PresetOpt, StageOpt, app, echo_json, with_geometry_options


@app.command()
@with_geometry_options
def gms(preset: str = PresetOpt, stage: int = StageOpt,
        mode: Optional[str] = typer.Option(None, "--mode", help="smooth | paper (default: smooth)."),
        slice_width_um: Optional[float] = typer.Option(None, "--slice-width-um",
                                                       help="Slice width of paper mode [um] (default 15)."),
        n_points: int = typer.Option(512, "--n-points", help="Points over one mesh cycle."),
        load_nm: Optional[float] = typer.Option(None, "--load-nm",
                                                help="Torque on the gear [N m] (crowned pairs: loaded GMS)."),
        fault: Optional[List[str]] = typer.Option(
            None, "--fault", help="Tooth fault, repeatable: TYPE:key=value,... e.g. "
                                  "spall:wheel=gear,tooth=0,start=0.2,end=0.8,depth_um=50,band_mm=0:2; the GMS "
                                  "then spans the fault period (n-points per mesh cycle)."),
        out: Optional[Path] = typer.Option(None, "--out", help="CSV file for the curve."),
        plot: Optional[Path] = typer.Option(None, "--plot", help="PNG figure."),
        as_json: bool = JsonOpt, geometry: GeometryOverrides = None):
    """Gear mesh stiffness over one mesh cycle: min / max / mean [N/m]."""
    check_outputs([("--out", out, "csv"), ("--plot", plot, "figure")])
    import numpy as np

    from .._io import write_csv
    from ..mesh.gms import gms_cycle
    from ..presets import get_preset, gms_options_for

    cfg = get_preset(preset, stage, **geometry.fields())
    _checks.integer("n_points", n_points, 16, 1_000_000)
    if load_nm is not None and cfg.crowning_um == 0:
        raise ValueError("--load-nm applies to crowned pairs only (--crowning-um > 0): the GMS does not depend on it")
    opts = gms_options_for(preset, mode=mode, slice_width_um=slice_width_um)
    opts.check_against(cfg)
    if fault:
        return _faulty(preset, stage, cfg, opts, fault_options(cfg, fault), n_points, out, plot, as_json)
    tau, k = gms_cycle(cfg, opts, n_points, load_nm=load_nm)
    tau, k = np.asarray(tau), np.asarray(k)
    res = {"preset": preset, "stage": stage, "mode": opts.mode, "slice_width_um": opts.slice_width_um,
           "n_points": n_points, "crowning_um": cfg.crowning_um, "load_nm": load_nm, "gms_min_N_per_m": float(k.min()), "gms_max_N_per_m": float(k.max()),
           "gms_mean_N_per_m": float(k.mean()),
           "gms_mean_per_width_N_per_mm_um": float(k.mean()) * 1e-6 / cfg.face_width_mm,
           "total_contact_ratio": cfg.summary()["total_contact_ratio"]}
    if out is not None:
        write_csv(out, "mesh_cycle_fraction,gms_N_per_m", np.column_stack([tau, k]))
        res["csv"] = str(out)
    if plot is not None:
        from .._io import save_figure
        from ..plots.gms import plot_gms

        save_figure(plot_gms(tau, k, title=f"{preset} GMS ({opts.mode})"), plot)
        res["plot"] = str(plot)
    if as_json:
        echo_json(res)
    else:
        typer.echo(f"GMS {preset} ({opts.mode}): min {res['gms_min_N_per_m']:.5g}  max {res['gms_max_N_per_m']:.5g}  "
                   f"mean {res['gms_mean_N_per_m']:.5g} N/m  ({res['gms_mean_per_width_N_per_mm_um']:.3f} N/(mm um))")


def parse_fault_options(cfg, specs) -> tuple:
    """The validated faults of repeated `--fault` specs on the stage `cfg` (before any work):
    a bad one is one line naming `--fault` and the spec (a tooth out of the wheel's range
    quotes that range)."""
    from ..mesh.faults import check_faults, parse_fault

    faults = []
    for spec in specs:
        try:
            faults.append(parse_fault(spec, cfg))
        except ValueError as e:
            msg = str(e)
            head = f"fault spec {spec!r}: "
            raise ValueError(f"--fault {spec!r}: {msg[len(head):] if msg.startswith(head) else msg}") from None
    try:
        return check_faults(cfg, faults)
    except ValueError as e:
        msg = str(e)
        raise ValueError("--fault: " + (msg[len("faults: "):] if msg.startswith("faults: ") else msg)) from None


def fault_options(cfg, specs) -> tuple:
    """`parse_fault_options`, with crowned pairs refused (the faulty GMS is not crowned)."""
    faults = parse_fault_options(cfg, specs)
    if cfg.crowning_um > 0:
        raise ValueError("--fault on a crowned pair (--crowning-um > 0) is not supported")
    return faults


def _faulty(preset, stage, cfg, opts, faults, n_points, out, plot, as_json):
    """The faulty GMS over the fault period (`gearjax.mesh.faults.faulty_gms`)."""
    import numpy as np

    from .._io import write_csv
    from ..mesh.faults import fault_spec, faulty_gms

    fg = faulty_gms(cfg, faults, opts, n_points)
    tau, k, h, f = (np.asarray(a) for a in (fg.tau, fg.gms, fg.healthy, fg.force))
    changed = np.nonzero(np.abs(k - h) > 1e-6 * np.abs(h))[0]
    res = {"preset": preset, "stage": stage, "mode": opts.mode, "slice_width_um": opts.slice_width_um,
           "faults": [fault_spec(x) for x in faults], "n_periods": fg.n_periods, "n_points_per_mesh": n_points,
           "gms_min_N_per_m": float(k.min()), "gms_max_N_per_m": float(k.max()), "gms_mean_N_per_m": float(k.mean()),
           "healthy_mean_N_per_m": float(h.mean()),
           "faulted_mesh_cycles": [float(tau[changed[0]]), float(tau[changed[-1]])] if changed.size else None,
           "fault_force_max_N": float(np.abs(f).max())}
    if out is not None:
        write_csv(out, "mesh_cycle,gms_N_per_m,healthy_gms_N_per_m,fault_force_N", np.column_stack([tau, k, h, f]))
        res["csv"] = str(out)
    if plot is not None:
        from .._io import save_figure
        from ..mesh.faults import fault_slice_maps
        from ..plots.gms import plot_faulty_gms

        save_figure(plot_faulty_gms(tau, k, h, title=f"{preset} faulty GMS ({opts.mode}): "
                                    + "; ".join(fault_spec(x) for x in faults),
                                    slice_maps=fault_slice_maps(cfg, faults, opts)), plot)
        res["plot"] = str(plot)
    if as_json:
        echo_json(res)
    else:
        typer.echo(f"faulty GMS {preset} ({opts.mode}) over {fg.n_periods} mesh cycles: min {res['gms_min_N_per_m']:.5g}  "
                   f"max {res['gms_max_N_per_m']:.5g}  mean {res['gms_mean_N_per_m']:.5g} N/m (healthy mean "
                   f"{res['healthy_mean_N_per_m']:.5g}); faulted mesh cycles {res['faulted_mesh_cycles']}")
