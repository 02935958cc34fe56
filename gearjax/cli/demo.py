"""`gearjax demo` (`make demo`): the main job on the default preset, results and figures under OUT.

GMS over one mesh cycle, then ideal and DIN7 signals at 40 rps, 10 N m (0.2 s kept,
50 kHz; `--fast`: 0.05 s) with their spectra; a JSON summary beside the figures.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from .._io import save_figure, write_json, write_npz
from .app import JsonOpt, PresetOpt, app, echo_json
from .paths import check_outputs

__all__ = ["run_demo"]


def run_demo(preset: str = "khk", out: Path = Path("out"), duration_s: float = 0.2) -> dict:
    """Write `<preset>_gms.png`, `<preset>_signal_{ideal,din7}.{png,npz}` and
    `<preset>_summary.json` under out; return the summary."""
    from ..dynamics.simulate import Simulator
    from ..mesh.deviations import ProfileErrorSpec
    from ..mesh.stiffness import gms_cycle
    from ..plots.gms import plot_gms
    from ..plots.signals import plot_signal
    from ..presets import get_train

    train = get_train(preset)                      # validates the preset name first
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    st = train.stages[0]
    tau, k = (np.asarray(a) for a in gms_cycle(st.geometry, st.gms, 512))
    figs = [save_figure(plot_gms(tau, k, title=f"{preset}: gear mesh stiffness over one mesh cycle"),
                        out / f"{preset}_gms.png")]
    sim = Simulator(train, fs_hz=50_000.0, duration_s=duration_s)
    cases = {}
    for label, spec in (("ideal", ProfileErrorSpec.ideal()), ("din7", ProfileErrorSpec(grade=7))):
        r = sim.simulate(40.0, 10.0, spec=spec, seed=0, draws=1)
        cases[label] = {"rms_g": r.rms()}
        sig = {name: v[0] for name, v in r.channels.items()}
        figs.append(save_figure(plot_signal(r.t, sig, r.fs_hz, title=f"{preset} {label}: 40 rps, 10 N m"),
                                out / f"{preset}_signal_{label}.png"))
        write_npz(out / f"{preset}_signal_{label}.npz", t=r.t, speed_rps=40.0, fs_hz=r.fs_hz, **sig)
    summary = {"preset": preset, "geometry": st.geometry.summary(),
               "gms_min_N_per_m": float(k.min()), "gms_max_N_per_m": float(k.max()),
               "gms_mean_N_per_m": float(k.mean()),
               "simulation": {"speed_rps": 40.0, "load_nm": 10.0, "fs_hz": 50_000.0, "duration_s": duration_s,
                              "settle_s": sim.settle_s,
                              "natural_frequencies_hz": [float(f) for f in sim.natural_frequencies_hz],
                              "cases": cases},
               "figures": [str(f) for f in figs]}
    write_json(out / f"{preset}_summary.json", summary)
    return summary


@app.command()
def demo(out: Path = typer.Option(Path("out"), "--out", help="Output directory."),
         preset: str = PresetOpt,
         fast: bool = typer.Option(False, "--fast", help="Short signals (0.05 s) for a quick check."),
         as_json: bool = JsonOpt):
    """The main job on the default preset: GMS, ideal and DIN7 signals, figures and a summary under OUT."""
    check_outputs([("--out", out, "dir")])
    summary = run_demo(preset, out, duration_s=0.05 if fast else 0.2)
    if as_json:
        echo_json(summary)
        return
    rms = summary["simulation"]["cases"]
    typer.echo(f"{preset}: GMS mean {summary['gms_mean_N_per_m']:.4g} N/m; vertical RMS ideal "
               f"{rms['ideal']['rms_g']['vertical']:.4g} g, DIN7 {rms['din7']['rms_g']['vertical']:.4g} g; "
               f"{len(summary['figures'])} figures and {preset}_summary.json in {out}")
