"""`gearjax demo` (`make demo`): the main job on the default preset, results and figures under OUT.

A healthy pair and the same pair with a fault on the gear (`DEMO_FAULT`), both with DIN 7
profile errors (seed 0) at 40 rps, 10 N m, 50 kHz (0.25 s kept; `--fast`: 0.06 s, one
revolution of the gear): the GMS of both, their signals and Welch PSDs, the order
spectra of their TSAs in the gear's shaft orders, their TSA and difference signals over one gear
revolution, and the gear's condition indicators (`gearjax.diagnostics`), printed and in
the JSON summary. One compiled program serves both: the faulty `Simulator`, and the same
simulator on the healthy system with its GMS table repeated over the fault period
(`Simulator.with_system`; both share the settle).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import typer

from .._io import save_figure, write_json, write_npz
from .app import JsonOpt, PresetOpt, app, echo_json
from .paths import check_outputs

__all__ = ["run_demo", "DEMO_FAULT", "healthy_system_like"]

#: the demo's fault (a spall on gear tooth 10: `gearjax.mesh.faults.parse_fault`)
DEMO_FAULT = "spall:wheel=gear,tooth=10,start=0.3,end=0.7,depth_um=30,band_mm=0:10"
SPEED_RPS, LOAD_NM, FS_HZ, GRADE = 40.0, 10.0, 50_000.0, 7
CHANNEL = "vertical"


def healthy_system_like(train, faulty_system):
    """The healthy system of `train` in the shapes of `faulty_system` (assembled with
    faults): each faulted mesh's one-period GMS table repeated over its n_periods, so
    that `Simulator.with_system` runs it with the faulty simulator's compiled program."""
    import equinox as eqx
    import jax.numpy as jnp

    from ..dynamics.assembly import assemble

    healthy = assemble(train)
    meshes = tuple(m if f.n_periods == 1 else dataclasses.replace(m, gms=jnp.tile(m.gms, f.n_periods),
                                                                  n_periods=f.n_periods)
                   for m, f in zip(healthy.meshes, faulty_system.meshes))
    return eqx.tree_at(lambda s: s.meshes, healthy, meshes)


def run_demo(preset: str = "khk", out: Path = Path("out"), duration_s: float = 0.25) -> dict:
    """Write `<preset>_{gms,signals,order_spectra,tsa}.png`, `<preset>_signal_{healthy,
    faulty}.npz` and `<preset>_summary.json` under out; return the summary."""
    from .. import diagnostics as D
    from .. import signals as S
    from ..dynamics.simulate import Simulator
    from ..mesh.deviations import ProfileErrorSpec
    from ..mesh.faults import fault_label, faulty_gms, parse_fault
    from ..mesh.gms import gms_cycle
    from ..plots.diagnostics import plot_tsa_difference, rotate_revolution
    from ..plots.gms import plot_gms_fault_zoom
    from ..plots.signals import plot_order_spectrum, plot_signal_comparison
    from ..presets import get_train

    train = get_train(preset)                      # validates the preset name first
    st = train.stages[0]
    g = st.geometry
    fault = parse_fault(DEMO_FAULT, g)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    z_p, z_g = int(g.teeth_pinion), int(g.teeth_gear)
    eps = float(g.summary()["total_contact_ratio"])
    _, k = (np.asarray(a) for a in gms_cycle(g, st.gms, 512))
    sim_f = Simulator(train, fs_hz=FS_HZ, duration_s=duration_s, faults=[fault])
    sim_h = sim_f.with_system(healthy_system_like(train, sim_f.system))
    fg = faulty_gms(g, [fault], st.gms, 512)
    tau, kf, kh = (np.asarray(a) for a in (fg.tau, fg.gms, fg.healthy))
    what = f"{fault.kind} on gear tooth {fault.tooth}"
    figs = [save_figure(plot_gms_fault_zoom(tau, kf, kh, (fault.tooth - 1.5, fault.tooth + eps + 1.5),
                                            title=f"{preset}: gear mesh stiffness, healthy and with a {what} "
                                                  f"({DEMO_FAULT})", fault_label=f"{what}"),
                        out / f"{preset}_gms.png")]
    spec = ProfileErrorSpec(grade=GRADE)
    ratio = z_p / z_g                              # gear speed / input speed
    res, cases, tsas, orders = {}, {}, {}, {}
    for label, sim in (("healthy", sim_h), ("faulty", sim_f)):
        r = sim.simulate(SPEED_RPS, LOAD_NM, spec=spec, seed=0, draws=1)
        x = r.channels[CHANNEL][0]
        ind = D.condition_indicators(x, r.fs_hz, z_g, speed_rps=SPEED_RPS, shaft_ratio=ratio)
        spr = ind["samples_per_rev"]
        start = SPEED_RPS * r.t[0] * z_p / z_g     # gear revolutions since tooth 0 engaged (t = 0)
        tsas[label] = rotate_revolution(D.time_synchronous_average(x, r.fs_hz, speed_rps=SPEED_RPS,
                                                                   samples_per_rev=spr, shaft_ratio=ratio), start)
        orders[label] = S.order_spectrum(tsas[label], spr)      # integer gear orders (the TSA's lines)
        n_rev = int(np.floor((len(x) - 1) / r.fs_hz * SPEED_RPS * ratio + 1e-9))
        res[label] = r
        cases[label] = {"rms_g": r.rms(), "gear_revolutions": n_rev,
                        "indicators": {"gear": {k_: (None if isinstance(v, float) and not np.isfinite(v) else v)
                                                for k_, v in ind.items()}}}
        write_npz(out / f"{preset}_signal_{label}.npz", t=r.t, speed_rps=SPEED_RPS, fs_hz=r.fs_hz,
                  **{n: v[0] for n, v in r.channels.items()})
    t = res["faulty"].t
    m = np.arange(np.ceil((SPEED_RPS * z_p * t[0] - fault.tooth) / z_g),
                  np.floor((SPEED_RPS * z_p * t[-1] - fault.tooth) / z_g) + 1)
    marks = (fault.tooth + m * z_g) / (SPEED_RPS * z_p)
    case = f"DIN {GRADE} profile errors, {SPEED_RPS:g} rps, {LOAD_NM:g} N m, {CHANNEL}"
    figs.append(save_figure(plot_signal_comparison(
        t, {lab: res[lab].channels[CHANNEL][0] for lab in ("healthy", "faulty")}, FS_HZ,
        mesh_hz=SPEED_RPS * z_p, marks={"faulty": marks}, mark_label=f"gear tooth {fault.tooth} engages",
        title=f"{preset}: healthy vs {what} ({case})"), out / f"{preset}_signals.png"))
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 6.5), constrained_layout=True)
    axes = fig.subplots(2, 1, sharex=True, sharey=True)
    for ax, lab, col in zip(axes, ("healthy", "faulty"), ("k", "tab:red")):
        o, a = orders[lab]
        plot_order_spectrum(o, a, [z_g * h for h in (1, 2, 3)], (None, 1.0), ax=ax, db=True, n_sidebands=3,
                            order_range=(0.0, 3.5 * z_g), color=col, sideband_names=("", "gear-shaft"), stems=True,
                            title=f"{lab}: order spectrum of the gear's TSA ({CHANNEL}, "
                                  f"{cases[lab]['gear_revolutions']} gear revolution(s); mesh order {z_g})")
        ax.set_xlabel("gear-shaft order (cycles / gear revolution)")
    fig.suptitle(f"{preset}: healthy vs {what} ({case})", fontsize=10)
    figs.append(save_figure(fig, out / f"{preset}_order_spectra.png"))
    gi = [cases[lab]["indicators"]["gear"] for lab in ("healthy", "faulty")]
    figs.append(save_figure(plot_tsa_difference(
        tsas["healthy"], tsas["faulty"], z_g, fault_tooth=fault.tooth, contact_ratio=eps, wheel="gear",
        indicators=gi, title=f"{preset}: TSA and difference signal over one gear revolution, healthy vs {what} "
                             f"({case})"), out / f"{preset}_tsa.png"))
    summary = {"preset": preset, "geometry": g.summary(),
               "gms_min_N_per_m": float(k.min()), "gms_max_N_per_m": float(k.max()),
               "gms_mean_N_per_m": float(k.mean()), "faulty_gms_min_N_per_m": float(kf.min()),
               "fault": {"spec": DEMO_FAULT, **fault_label(fault)},
               "simulation": {"speed_rps": SPEED_RPS, "load_nm": LOAD_NM, "fs_hz": FS_HZ, "duration_s": duration_s,
                              "grade": GRADE, "seed": 0, "settle_s": sim_f.settle_s, "channel": CHANNEL,
                              "natural_frequencies_hz": [float(f) for f in sim_h.natural_frequencies_hz],
                              "cases": cases},
               "figures": [str(f) for f in figs]}
    write_json(out / f"{preset}_summary.json", summary)
    return summary


@app.command()
def demo(out: Path = typer.Option(Path("out"), "--out", help="Output directory."),
         preset: str = PresetOpt,
         fast: bool = typer.Option(False, "--fast", help="Short signals (0.06 s, one gear revolution) for a quick check."),
         as_json: bool = JsonOpt):
    """The main job on the default preset: healthy and faulty (a spall on the gear) GMS, signals, order spectra,
    TSA / difference signals and condition indicators, figures and a summary under OUT."""
    check_outputs([("--out", out, "dir")])
    summary = run_demo(preset, out, duration_s=0.06 if fast else 0.25)
    if as_json:
        echo_json(summary)
        return
    c = summary["simulation"]["cases"]
    typer.echo(f"{preset}: GMS mean {summary['gms_mean_N_per_m']:.4g} N/m (faulty min "
               f"{summary['faulty_gms_min_N_per_m']:.4g}); fault {summary['fault']['spec']}")
    typer.echo(f"{CHANNEL} RMS: healthy {c['healthy']['rms_g'][CHANNEL]:.4g} g, faulty "
               f"{c['faulty']['rms_g'][CHANNEL]:.4g} g")
    typer.echo(f"gear TSA condition indicators ({c['faulty']['gear_revolutions']} revolutions): healthy | faulty")
    for name in ("rms", "kurtosis", "fm0", "fm4", "envelope_rms", "envelope_kurtosis"):
        h, f = (c[lab]["indicators"]["gear"][name] for lab in ("healthy", "faulty"))
        typer.echo(f"  {name:18s} {'-' if h is None else format(h, '.4g'):>10s} | {'-' if f is None else format(f, '.4g')}")
    typer.echo(f"{len(summary['figures'])} figures, 2 signal files and {preset}_summary.json in {out}")
