"""CLI commands `tolerances` and `errors` (registered on `gearjax.cli.app` on import)."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from ..random import check_seed
from .paths import check_outputs
from .app import GeometryOverrides, JsonOpt, PresetOpt, StageOpt, app, echo_json, with_geometry_options

__all__ = ["tolerances", "errors"]


# a negative number is read as a number (then refused or accepted by its range), not as an option
@app.command(name="tolerances", context_settings={"ignore_unknown_options": True})
def tolerances(grade: int = typer.Argument(..., help="Quality grade / class."),
               module_mm: float = typer.Argument(..., help="Normal module [mm]."),
               diameter_mm: float = typer.Argument(..., help="Reference diameter [mm]."),
               source: str = typer.Option("bgu", "--source", help="bgu | iso1328-2013 | iso1328-1995"),
               helix_angle_deg: float = typer.Option(0.0, "--helix-angle-deg", help="Helix angle [deg]."),
               as_json: bool = JsonOpt):
    """Profile tolerances f_Ha, f_f, random amplitude (and F_a) [um] of one wheel."""
    import dataclasses

    from ..mesh.tolerances import profile_tolerances

    tol = profile_tolerances(grade, module_mm, diameter_mm, source, helix_angle_deg)
    out = dataclasses.asdict(tol)
    if as_json:
        echo_json(out)
        return
    fa = "" if tol.F_a_um is None else f"  F_a {tol.F_a_um:g}"
    typer.echo(f"{source} grade {tol.grade} (m {module_mm:g} mm, d {diameter_mm:g} mm): f_Ha {tol.f_Ha_um:g}  "
               f"f_f {tol.f_f_um:g}  random +-{tol.random_amplitude_um:g}{fa} um")


@app.command(name="errors")
@with_geometry_options
def errors(preset: str = PresetOpt, stage: int = StageOpt,
           grade: int = typer.Option(7, "--grade", help="Quality grade (0 = ideal for bgu)."),
           source: str = typer.Option("bgu", "--source", help="bgu | iso1328-2013 | iso1328-1995"),
           seed: int = typer.Option(0, "--seed", help="Random seed (jax.random.key)."),
           mode: Optional[str] = typer.Option(None, "--mode", help="GMS mode: smooth | paper."),
           n_per_mesh: int = typer.Option(64, "--n-per-mesh", help="Samples per mesh period."),
           plot: Optional[Path] = typer.Option(None, "--plot", help="PNG of the per-slice errors (Fig. 10)."),
           fault: Optional[List[str]] = typer.Option(
               None, "--fault", help="Tooth fault, repeatable (TYPE:key=value,..., as `gms --fault`): the figure "
                                     "adds the faulted slices, the JSON the fault's deviation force."),
           as_json: bool = JsonOpt, geometry: GeometryOverrides = None):
    """One draw of profile errors: per-wheel f_Ha mean and the excitation force over the hunting period
    (with --fault: and the faulted slices' deviation force over the fault period)."""
    import jax
    import numpy as np

    from ..mesh.deviations import ProfileErrorSpec, draw_profile_errors
    from ..mesh.excitation import force_over_hunting_period, mesh_excitation, per_slice_error_map
    from ..presets import deviation_conventions_for, get_preset, gms_options_for

    check_outputs([("--plot", plot, "figure")])
    check_seed(seed)
    cfg = get_preset(preset, stage, **geometry.fields())
    opts = gms_options_for(preset, mode=mode)
    opts.check_against(cfg)
    faults = ()
    if fault:
        from .gms import fault_options

        faults = fault_options(cfg, fault)
    conventions = deviation_conventions_for(preset)             # the preset's (bgu: the reference's)
    spec = ProfileErrorSpec(grade=grade, source=source, conventions=conventions)
    err = draw_profile_errors(jax.random.key(seed), cfg, spec)
    exc = mesh_excitation(cfg, err, opts, conventions=conventions)
    _, f = force_over_hunting_period(exc, n_per_mesh)
    f = np.asarray(f)
    tp, tg = spec.tolerances(cfg)
    out = {"preset": preset, "grade": grade, "source": source, "seed": seed, "mode": opts.mode,
           "nominal_f_Ha_um": {"pinion": tp.f_Ha_um, "gear": tg.f_Ha_um},
           "mean_f_Ha_um": {"pinion": float(np.mean(err.pinion.f_Ha)) * 1e6,
                            "gear": float(np.mean(err.gear.f_Ha)) * 1e6},
           "hunting_period_meshes": exc.hunting_period,
           "excitation_rms_N": float(np.sqrt(np.mean(f**2))),
           "excitation_peak_N": float(np.max(np.abs(f)))}
    maps = None
    if faults:
        from ..mesh.faults import fault_slice_maps, fault_spec, faulty_gms

        fg = faulty_gms(cfg, faults, opts, n_per_mesh)
        ff = np.asarray(fg.force)
        out.update(faults=[fault_spec(x) for x in faults], fault_period_meshes=fg.n_periods,
                   fault_force_rms_N=float(np.sqrt(np.mean(ff**2))), fault_force_peak_N=float(np.max(np.abs(ff))))
        maps = fault_slice_maps(cfg, faults, opts) if plot is not None else None
    if plot is not None:
        from .._io import save_figure
        from ..plots.errors import plot_error_map

        save_figure(plot_error_map(per_slice_error_map(cfg, err, opts), fault_maps=maps,
                                   title=f"{preset}: profile errors, {source} grade {grade}, seed {seed}"
                                   + ("" if not faults else "; " + "; ".join(out["faults"]))), plot)
        out["plot"] = str(plot)
    if as_json:
        echo_json(out)
        return
    typer.echo(f"{preset} {source} grade {grade} seed {seed} ({opts.mode}): mean f_Ha pinion "
               f"{out['mean_f_Ha_um']['pinion']:.3f} um, gear {out['mean_f_Ha_um']['gear']:.3f} um")
    typer.echo(f"excitation over {exc.hunting_period} meshes: RMS {out['excitation_rms_N']:.4g} N, "
               f"peak {out['excitation_peak_N']:.4g} N" + (f"; plot {plot}" if plot else ""))
    if faults:
        typer.echo(f"fault deviation force over {out['fault_period_meshes']} meshes: RMS {out['fault_force_rms_N']:.4g} N, "
                   f"peak {out['fault_force_peak_N']:.4g} N ({'; '.join(out['faults'])})")
