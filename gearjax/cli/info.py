"""`gearjax info`: geometry, contact ratios, masses, inertias and natural frequencies."""
from __future__ import annotations

import typer

from .app import GeometryOverrides, JsonOpt, PresetOpt, StageOpt, app, echo_json, with_geometry_options


@app.command()
@with_geometry_options
def info(preset: str = PresetOpt, stage: int = StageOpt,
         methods: bool = typer.Option(False, "--methods", help="Print the solution methods' support table "
                                                              "(gearjax.dynamics.methods) instead."),
         as_json: bool = JsonOpt, geometry: GeometryOverrides = None):
    """Geometry summary: radii, contact ratios, masses, inertias; natural frequencies [Hz] of the train."""
    if methods:
        return _methods(as_json)
    from ..dynamics.assembly import assemble, natural_frequencies
    from ..presets import get_train

    train = get_train(preset, stage=stage, **geometry.fields())
    cfg = train.stages[stage].geometry
    s_ = assemble(train)
    f, _ = natural_frequencies(s_.mass, s_.K_mean())
    out = {"preset": preset, "stage": stage, "n_stages": len(train.stages), "geometry": cfg.summary(),
           "natural_frequencies_hz": [float(v) for v in f], "dof_names": list(train.dof_names)}
    if as_json:
        echo_json(out)
        return
    s = out["geometry"]
    typer.echo(f"preset {preset} (stage {stage} of {len(train.stages)}): m_t {s['transverse_module_mm']:.4f} mm, "
               f"alpha_t {s['transverse_pressure_angle_deg']:.3f} deg, a {s['center_distance_mm']:.3f} mm")
    typer.echo(f"contact ratios: transverse {s['transverse_contact_ratio']:.5f}, overlap "
               f"{s['overlap_ratio']:.5f}, total {s['total_contact_ratio']:.5f}")
    for w in ("pinion", "gear"):
        p = s[w]
        typer.echo(f"{w:6s} z={p['teeth']:3d}  r_p {p['pitch_radius_mm']:.3f}  r_b {p['base_radius_mm']:.3f}  "
                   f"r_a {p['tip_radius_mm']:.3f}  r_f {p['root_radius_mm']:.3f} mm  m {p['mass_kg']:.5g} kg  "
                   f"J {p['polar_inertia_kgm2']:.5g}  I {p['tilt_inertia_kgm2']:.5g} kg m^2")
    typer.echo("natural frequencies [Hz]: " + " ".join(f"{v:.1f}" for v in out["natural_frequencies_hz"]))


def _methods(as_json: bool) -> None:
    """The support table: per feature, per method "yes" or the reason it is refused."""
    from ..dynamics.methods import METHODS, support_table

    rows = support_table()
    if as_json:
        echo_json({"methods": list(METHODS),
                   "features": [{"feature": f, "description": d, "support": {m: not r for m, r in by.items()},
                                 "refusal": {m: r for m, r in by.items() if r}} for f, d, by in rows]})
        return
    w = max(len(f) for f, _, _ in rows)
    typer.echo(f"{'feature':{w}s}  " + "  ".join(f"{m:7s}" for m in METHODS) + "  what")
    for f, d, by in rows:
        typer.echo(f"{f:{w}s}  " + "  ".join(f"{'yes' if not by[m] else 'no':7s}" for m in METHODS) + f"  {d}")
    for f, _, by in rows:
        for m, r in by.items():
            if r:
                typer.echo(f"  {m} refuses {f}: {r}")
