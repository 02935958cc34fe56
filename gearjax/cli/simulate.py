"""`gearjax simulate`: vibration signals of any preset (with geometry overrides) for N
draws of profile errors, or of a calibrated model (`--params FIT.json`); speed and load
may vary in time (`--speed-profile`, `--speed-fluct-pct`, `--load-fluct-pct`;
`gearjax.dynamics.speed`), and `--channels ... tach` adds the simulated tachometer."""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import List, Optional

import typer

from .paths import check_outputs
from .app import GeometryOverrides, JsonOpt, PresetOpt, StageOpt, app, echo_json, with_geometry_options

__all__ = ["simulate"]

_DEFAULTS = dict(grade=0, source="bgu", duration_s=0.2, fs_hz=50_000.0, load_nm=10.0)


@app.command()
@with_geometry_options
def simulate(preset: str = PresetOpt, stage: int = StageOpt,
             speed_rps: Optional[float] = typer.Option(None, "--speed-rps", help="Input speed [rps] (default 40)."),
             speed_profile: Optional[str] = typer.Option(
                 None, "--speed-profile", help="Input speed profile instead of --speed-rps: constant:RPS, "
                                               "ramp:START_RPS:END_RPS[:RAMP_S[:DELAY_S]] (linear, from the end of "
                                               "the settle + DELAY_S (default 0), over RAMP_S (default: the kept "
                                               "duration); the settle runs at START_RPS), or table:FILE.csv "
                                               "(columns t_s,rps; t = 0 at the start of the settle)."),
             speed_fluct_pct: Optional[float] = typer.Option(
                 None, "--speed-fluct-pct", help="Random speed fluctuation, RMS [% of the mean speed] "
                                                 "(band-limited noise, seeded by --seed)."),
             speed_fluct_bw_hz: Optional[float] = typer.Option(
                 None, "--speed-fluct-bw-hz", help="Bandwidth of the speed fluctuation [Hz] (default 10; needs "
                                                   "--speed-fluct-pct)."),
             load_fluct_pct: Optional[float] = typer.Option(
                 None, "--load-fluct-pct", help="Brake-torque fluctuation [% of --load-nm]: the amplitude of a "
                                                "sine with --load-fluct-order or --load-fluct-hz, else the RMS of "
                                                "band-limited noise (--load-fluct-bw-hz)."),
             load_fluct_order: Optional[float] = typer.Option(
                 None, "--load-fluct-order", help="Order of the load fluctuation [per input revolution]."),
             load_fluct_hz: Optional[float] = typer.Option(None, "--load-fluct-hz",
                                                           help="Frequency of the load fluctuation [Hz]."),
             load_fluct_bw_hz: Optional[float] = typer.Option(
                 None, "--load-fluct-bw-hz", help="Bandwidth of the random load fluctuation [Hz] (default 10; "
                                                  "needs --load-fluct-pct without --load-fluct-order/-hz)."),
             channels: Optional[str] = typer.Option(
                 None, "--channels", help="Output channels, comma-separated (default: the preset's), e.g. "
                                          "vertical,speed_in,tach (gearjax.dynamics.simulate: tach, tach_out "
                                          "are 0/5 V pulse trains)."),
             tach_ppr: Optional[int] = typer.Option(None, "--tach-ppr",
                                                    help="Tach pulses per revolution (default 1; needs a tach "
                                                         "channel in --channels)."),
             load_nm: Optional[float] = typer.Option(None, "--load-nm", help="Brake torque [N m] (default 10)."),
             load_label: Optional[str] = typer.Option(None, "--load-label",
                                                      help="With --params: a load label of the fit (e.g. High)."),
             grade: Optional[int] = typer.Option(None, "--grade",
                                                 help="Quality grade (0 = ideal profile, bgu only; default 0)."),
             source: Optional[str] = typer.Option(None, "--source",
                                                  help="Tolerance source: bgu | iso1328-2013 | iso1328-1995."),
             duration_s: Optional[float] = typer.Option(None, "--duration-s", help="Kept signal [s] (default 0.2)."),
             settle_s: Optional[float] = typer.Option(None, "--settle-s", help="Discarded transient [s]."),
             fs_hz: Optional[float] = typer.Option(None, "--fs", help="Output sampling rate [Hz] (default 50000)."),
             oversample: int = typer.Option(1, "--oversample",
                                            help="Simulate on a grid q times finer and low-pass the accelerations "
                                                 "before sampling at --fs (anti-aliasing; needs --settle-s >= "
                                                 "25 / fs)."),
             seed: int = typer.Option(0, "--seed", help="Random seed of the profile errors."),
             draws: int = typer.Option(1, "--draws", help="Number of profile-error draws."),
             zeta: Optional[float] = typer.Option(None, "--zeta", help="Modal damping ratio (default 0.05)."),
             contact_loss: bool = typer.Option(False, "--contact-loss", help="Clip the mesh force at separation."),
             load_centre: str = typer.Option("fixed", "--load-centre",
                                             help="fixed | moving: the mesh force's resultant at the face centre, "
                                                  "or following the contact lines across the face (helical tilt)."),
             method: str = typer.Option("etdrk4", "--method",
                                        help="etdrk4 | modal: the solution method (gearjax.dynamics.methods; "
                                             "`gearjax info --methods` lists what each supports)."),
             params: Optional[Path] = typer.Option(None, "--params", help="Calibrated fit (JSON) to apply."),
             deviations: Optional[Path] = typer.Option(
                 None, "--deviations", help="Per-tooth profile deviations (.npz from save_deviations, or a "
                                            "<case>_errs_in_um.csv beside its _errs_out_um.csv) [um]; replaces "
                                            "the random draws."),
             fault: Optional[List[str]] = typer.Option(
                 None, "--fault", help="Tooth fault on --stage, repeatable: TYPE:key=value,... e.g. "
                                       "spall:wheel=gear,tooth=0,start=0.2,end=0.8,depth_um=50,band_mm=0:2 "
                                       "(types: missing, breakage, spall, through, destruction, crack; "
                                       "gearjax.mesh.faults.parse_fault)."),
             eccentricity_um: Optional[float] = typer.Option(
                 None, "--eccentricity-um", help="Eccentricity (runout) of both wheels of --stage [um] "
                                                 "(gearjax.mesh.modulation.Eccentricity)."),
             eccentricity_pinion_um: Optional[float] = typer.Option(None, "--eccentricity-pinion-um",
                                                                    help="Pinion eccentricity [um] (overrides)."),
             eccentricity_gear_um: Optional[float] = typer.Option(None, "--eccentricity-gear-um",
                                                                  help="Gear eccentricity [um] (overrides)."),
             eccentricity_phase_deg: float = typer.Option(0.0, "--eccentricity-phase-deg",
                                                          help="Phase of both eccentricities at t = 0 [deg]."),
             pitch_grade: Optional[int] = typer.Option(
                 None, "--pitch-grade", help="Random pitch deviations, ISO 1328-1:2013 flank tolerance class 1-11 "
                                             "(f_pT, F_pT per wheel)."),
             pitch_fpt_um: Optional[float] = typer.Option(None, "--pitch-fpt-um",
                                                          help="Single pitch tolerance f_pt [um] (overrides the class)."),
             chain_resonance: Optional[List[str]] = typer.Option(
                 None, "--chain-resonance", help="Transmission-path mode FREQ_HZ[,ZETA[,GAIN]], repeatable "
                                                 "(gearjax.chain.MeasurementChain)."),
             snr_db: Optional[float] = typer.Option(None, "--snr-db", help="Sensor noise: SNR [dB]."),
             decimate: int = typer.Option(1, "--decimate", help="Decimate the measured signals by this factor "
                                                                "(with a Butterworth anti-alias filter)."),
             float32: bool = typer.Option(False, "--float32", help="Measured signals as float32."),
             out: Optional[Path] = typer.Option(None, "--out", help="Signals (.npz)."),
             plot: Optional[Path] = typer.Option(None, "--plot", help="Figure (PNG): signal and spectrum."),
             as_json: bool = JsonOpt, geometry: GeometryOverrides = None):
    """Simulate vibration signals; prints per-channel RMS [g]."""
    check_outputs([("--out", out, "npz"), ("--plot", plot, "figure")], _input_files(params, deviations, speed_profile))
    ecc, pitch, chain = _modulation_options(eccentricity_um, eccentricity_pinion_um, eccentricity_gear_um,
                                            eccentricity_phase_deg, pitch_grade, pitch_fpt_um, chain_resonance,
                                            snr_db, decimate, float32)
    from .. import _checks
    from ..dynamics.methods import METHODS, refuse

    _checks.choice("--method", method, tuple(METHODS))
    if params is not None:
        fixed = {"--method": None if method == "etdrk4" else method, "--grade": grade, "--source": source, "--duration-s": duration_s, "--settle-s": settle_s,
                 "--fs": fs_hz, "--zeta": zeta, "--contact-loss": contact_loss or None,
                 "--oversample": None if oversample == 1 else oversample,
                 **{f"--{k.replace('_', '-')}": v for k, v in geometry.fields().items()}}
        given = [k for k, v in fixed.items() if v is not None]
        if given:
            raise ValueError(f"{given[0]} cannot be combined with --params (the fit fixes it)")
        if stage != 0:
            raise ValueError("--stage cannot be combined with --params (the fit fixes the geometry)")
        if deviations is not None:
            raise ValueError("--deviations cannot be combined with --params (the fit draws its own errors)")
        if fault:
            raise ValueError("--fault cannot be combined with --params")
        if ecc is not None or pitch is not None or chain is not None:
            raise ValueError("--eccentricity-*, --pitch-* and the chain options cannot be combined with --params")
        varying = {"--speed-profile": speed_profile, "--speed-fluct-pct": speed_fluct_pct,
                   "--speed-fluct-bw-hz": speed_fluct_bw_hz, "--load-fluct-pct": load_fluct_pct,
                   "--load-fluct-bw-hz": load_fluct_bw_hz, "--channels": channels, "--tach-ppr": tach_ppr}
        given = [k for k, v in varying.items() if v is not None]
        if given:
            raise ValueError(f"{given[0]} cannot be combined with --params")
        return _simulate_fit(params, preset, 40.0 if speed_rps is None else speed_rps, load_nm, load_label, draws,
                             seed, out, plot, as_json)
    if load_label is not None:
        raise ValueError("--load-label needs --params (a fit that maps labels to torques)")
    for flag, value in (("--speed-profile", speed_profile), ("--speed-fluct-pct", speed_fluct_pct),
                        ("--load-fluct-pct", load_fluct_pct)):
        if value is not None:
            refuse(method, "speed_profile", flag)
    if contact_loss:
        refuse(method, "contact_loss", "--contact-loss")
    if load_centre == "moving":
        refuse(method, "moving_load_centre", "--load-centre moving")
    from ..dynamics.limits import check_operating_point, check_request_memory, default_channels
    from ..presets import get_train
    from ..random import check_seed

    # every check before anything is built or allocated (no solver is imported until here)
    fs_ = _checks.number("fs_hz", _DEFAULTS["fs_hz"] if fs_hz is None else fs_hz, 0.0, 1e8, lo_open=True, unit="Hz")
    dur = _checks.number("duration_s", _DEFAULTS["duration_s"] if duration_s is None else duration_s, 0.0, 1e5,
                         lo_open=True, unit="s")
    if deviations is not None and (grade is not None or source is not None or draws != 1):
        raise ValueError("--deviations replaces the random draws: do not combine it with --grade, --source or --draws")
    grade = _DEFAULTS["grade"] if grade is None else grade
    source = _DEFAULTS["source"] if source is None else source
    load = _DEFAULTS["load_nm"] if load_nm is None else load_nm
    _checks.integer("draws", draws, 1, None)
    check_seed(seed)
    base = get_train(preset, stage=stage, **geometry.fields())
    names = default_channels(base) if channels is None else tuple(c.strip() for c in channels.split(","))
    check_request_memory(base.n_dof, int(round(dur * fs_)), len(names), draws)
    for nm in set(names) & {"tach", "tach_out"}:
        refuse(method, "tach_channels", f"--channels {nm}")
    if tach_ppr is not None and not set(names) & {"tach", "tach_out"}:
        raise ValueError(f"--tach-ppr needs a tach channel: add tach or tach_out to --channels "
                         f"(the channels are {','.join(names)})")
    tach_ppr = 1 if tach_ppr is None else _checks.integer("--tach-ppr", tach_ppr, 1, 10_000)
    if chain is not None:
        _check_chain_record(chain, dur, fs_, chain_resonance or [])
    profiles = _ProfileOptions(speed_rps, speed_profile, speed_fluct_pct, speed_fluct_bw_hz, load, load_fluct_pct,
                               load_fluct_order, load_fluct_hz, load_fluct_bw_hz, seed, dur)
    check_operating_point(base, fs_, *profiles.build(0.0))
    if pitch is not None:
        try:
            pitch.tolerances_um(base.stages[stage].geometry)       # ISO 1328-1 scope, before building
        except ValueError as e:
            raise ValueError(f"--pitch-grade: {e}") from None
    faults = ()
    if fault:
        from .gms import parse_fault_options

        faults = parse_fault_options(base.stages[stage].geometry, fault)
    dev = None if deviations is None else _load_deviations(deviations, base.stages[stage].geometry)

    from ..dynamics.methods import method_named
    from ..dynamics.simulate import Simulator
    from ..mesh.deviations import ProfileErrorSpec
    from ..mesh.faults import fault_spec

    spec = ProfileErrorSpec(grade=grade, source=source)
    train = base if zeta is None else get_train(preset, rig=base.rig.replace(zeta=zeta), stage=stage,
                                                **geometry.fields())
    excitations = None
    if deviations is not None:
        from ..mesh.excitation import train_excitations

        excitations = train_excitations(train, dev, train.stages[stage].deviations, stage=stage)
    sim = Simulator(train, fs_hz=_DEFAULTS["fs_hz"] if fs_hz is None else fs_hz,
                    duration_s=_DEFAULTS["duration_s"] if duration_s is None else duration_s,
                    settle_s=settle_s, contact_loss=contact_loss, channels=names, tach_pulses_per_rev=tach_ppr,
                    oversample=oversample, load_centre=load_centre, method=method_named(method),
                    faults=tuple(tuple(faults) if j == stage else () for j in range(len(train.stages))))
    speed, load_arg = profiles.build(sim.settle_s)
    if ecc is not None or pitch is not None:
        from ..dynamics.modulated import modulated_excitations

        mod = modulated_excitations(sim, draws, spec=None if excitations is not None or spec.is_ideal else spec,
                                    base=excitations, eccentricity=ecc, pitch=pitch, seed=seed, load_nm=load,
                                    stage=stage)
        excitations = mod if mod is not None else excitations
    res = sim.simulate(speed, load_arg, spec=spec, seed=seed, draws=draws, excitations=excitations)
    if chain is not None:
        res = chain.apply_to_result(res, seed=seed)
    res = type(res)(t=res.t, channels=res.channels, fs_hz=res.fs_hz, speed_rps=res.speed_rps, load_nm=res.load_nm,
                    meta={**res.meta, "preset": preset, "grade": None if deviations else grade,
                          "source": None if deviations else source, "geometry_overrides": geometry.fields(),
                          **({"deviations": str(deviations)} if deviations else {}),
                          **({"faults": [fault_spec(f) for f in faults]} if faults else {}),
                          **({"load_centre": load_centre} if load_centre != "fixed" else {}),
                          **({"eccentricity_um": dataclasses.asdict(ecc)} if ecc is not None else {}),
                          **({"pitch": dataclasses.asdict(pitch)} if pitch is not None else {})})
    _report(res, preset, f"deviations {Path(deviations).name}" if deviations else f"grade {grade}", out, plot,
            as_json, speed=speed, train=sim.train)


def _input_files(params, deviations, speed_profile) -> list:
    """The (option, path) input files of a simulate call (a CSV deviation file's gear
    file beside it included)."""
    files = [("--params", params), ("--deviations", deviations)]
    if deviations is not None and Path(deviations).name.endswith("_errs_in_um.csv"):
        p = Path(deviations)
        files.append(("--deviations (its gear file)", p.with_name(p.name.replace("_errs_in_um.csv",
                                                                                  "_errs_out_um.csv"))))
    if speed_profile is not None and speed_profile.startswith("table:"):
        files.append(("--speed-profile", Path(speed_profile[len("table:"):])))
    return files


def _load_deviations(path, geometry):
    """The deviations of --deviations, read and checked (one line naming the option for
    any unreadable file: missing, empty, not a zip, wrong arrays)."""
    import zipfile

    from ..mesh.deviations import load_deviations

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"--deviations {path}: " + ("not a file" if path.exists() else "file not found"))
    if path.stat().st_size == 0:
        raise ValueError(f"--deviations {path}: the file is empty")
    if path.suffix == ".npz":
        with open(path, "rb") as fh:
            if fh.read(4) != b"PK\x03\x04":
                raise ValueError(f"--deviations {path}: not an .npz file (not a zip archive)")
    try:
        return load_deviations(path, geometry=geometry)
    except zipfile.BadZipFile:
        raise ValueError(f"--deviations {path}: not an .npz file (not a zip archive)") from None
    except (ValueError, OSError, EOFError, KeyError, UnicodeDecodeError) as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise ValueError(f"--deviations {path}: {msg}") from None


def _check_chain_record(chain, duration_s: float, fs_hz: float, specs) -> None:
    """The chain against the record it will filter (a resonance's decay time within the
    record, the decimation), before any simulation; messages name the options."""
    try:
        chain.check_signal(max(2, int(round(duration_s * fs_hz))), fs_hz)
    except ValueError as e:
        msg = str(e)
        if msg.startswith("resonances[") and "]." in msg:
            i = int(msg[len("resonances["):msg.index("]")])
            spec = specs[i] if i < len(specs) else str(i)
            msg = f"--chain-resonance {spec}: {msg[msg.index('].') + 2:]}"
        elif msg.startswith("decimate"):
            msg = "--decimate" + msg[len("decimate"):]
        raise ValueError(msg) from None


def _modulation_options(ecc_um, ecc_p, ecc_g, phase, pitch_grade, fpt, resonances, snr_db, decimate, float32):
    """Eccentricity, PitchErrorSpec and MeasurementChain of the options (validated: a bad
    value is a ValueError naming the option), None where not asked for."""
    from ..chain import MeasurementChain
    from ..mesh.modulation import Eccentricity, PitchErrorSpec

    ecc = None
    if ecc_um is not None or ecc_p is not None or ecc_g is not None:
        both = 0.0 if ecc_um is None else ecc_um
        try:
            ecc = Eccentricity(both if ecc_p is None else ecc_p, both if ecc_g is None else ecc_g, phase, phase)
        except ValueError as e:
            msg = str(e)
            for name, flag in (("pinion_eccentricity_um", "--eccentricity-pinion-um" if ecc_p is not None
                                else "--eccentricity-um"),
                               ("gear_eccentricity_um", "--eccentricity-gear-um" if ecc_g is not None
                                else "--eccentricity-um"),
                               ("pinion_phase_deg", "--eccentricity-phase-deg")):
                msg = msg.replace(name, flag, 1) if msg.startswith(name) else msg
            raise ValueError(msg) from None
    elif phase != 0.0:
        raise ValueError("--eccentricity-phase-deg needs --eccentricity-um (or a per-wheel eccentricity)")
    pitch = None
    if pitch_grade is not None or fpt is not None:
        try:
            pitch = PitchErrorSpec(grade=pitch_grade, f_pt_um=fpt)
        except ValueError as e:
            raise ValueError(str(e).replace("pitch_grade", "--pitch-grade", 1).replace("f_pt_um", "--pitch-fpt-um", 1)) \
                from None
    chain = None
    if resonances or snr_db is not None or decimate != 1 or float32:
        modes = []
        for r in resonances or []:
            try:
                vals = tuple(float(v) for v in r.split(","))
            except ValueError:
                vals = ()
            if not 1 <= len(vals) <= 3:
                raise ValueError(f"--chain-resonance {r!r} must be FREQ_HZ[,ZETA[,GAIN]] (numbers)")
            modes.append(vals)
        try:
            chain = MeasurementChain(resonances=modes, snr_db=snr_db, decimate=decimate, float32=float32)
        except ValueError as e:
            msg = str(e)
            for name, flag in (("resonances", "--chain-resonance"), ("snr_db", "--snr-db"),
                               ("decimate", "--decimate")):
                if msg.startswith(name):
                    msg = flag + msg[len(name):]
            raise ValueError(msg) from None
    return ecc, pitch, chain


def _report(res, preset, what, out, plot, as_json, extra=None, speed=None, train=None):
    rms = res.rms()
    summary = {"preset": preset, "speed_rps": res.speed_rps, "load_nm": res.load_nm, "fs_hz": res.fs_hz,
               "duration_s": len(res.t) / res.fs_hz, **{k: v for k, v in res.meta.items()},
               **(extra or {}), "rms_g": rms, "rms_per_draw_g": res.rms_per_draw()}
    if out is not None:
        res.save(out)
        summary["out"] = str(out)
    if plot is not None:
        _plot(res, train, preset, what, plot, speed)
        summary["plot"] = str(plot)
    if as_json:
        echo_json(summary)
    else:
        typer.echo(f"{preset} {res.speed_rps:g} rps {res.load_nm:g} N m {what} ({res.meta['draws']} draw(s)): "
                   + ", ".join(f"{k} {v:.4g} {_unit(k)}" for k, v in rms.items()))


def _plot(res, train, preset, what, path, speed=None):
    """The first draw's figure (`gearjax.plots.signals.plot_signal`): per channel the signal
    and its Welch PSD with the mesh frequency marked (a spectrogram with the mesh-order
    tracks when the speed varies), and the order spectrum of the first acceleration; the
    mesh orders from `train`, the one simulated."""
    import numpy as np

    from .._io import save_figure
    from ..plots.signals import plot_signal

    mesh = [1.0 * train.stages[0].geometry.teeth_pinion]
    if len(train.stages) == 2:
        g = train.stages[0].geometry
        mesh.append(train.stages[1].geometry.teeth_pinion * g.teeth_pinion / g.teeth_gear)
    sp = res.speed_rps
    if speed is not None and not isinstance(speed, (int, float)):
        import jax.numpy as jnp

        sp = np.asarray(speed.speed_rps(jnp.asarray(res.t)))
    save_figure(plot_signal(res.t, {k: v[0] for k, v in res.channels.items()}, res.fs_hz,
                            title=f"{preset}: {res.speed_rps:g} rps (mean), {res.load_nm:g} N m, {what}",
                            mesh_orders=mesh, speed_rps=sp, units={k: _unit(k) for k in res.channels}), path)


def _unit(channel: str) -> str:
    """The unit of a channel's RMS as printed (gearjax.dynamics.simulate's table)."""
    for prefix, unit in (("tach", "V"), ("speed_", "rps"), ("mesh_force_", "N"), ("dte_", "m"), ("acc_", "SI")):
        if channel.startswith(prefix):
            return unit
    return "g"


class _ProfileOptions:
    """The speed and load options, parsed and checked (ValueError naming the option);
    `build(settle_s)` gives (speed, load): numbers, or profiles on the simulation clock
    (a ramp starts at the end of the settle, which `build` is given)."""

    def __init__(self, speed_rps, spec, fluct_pct, fluct_bw, load, load_pct, load_order, load_hz, load_bw, seed,
                 duration_s):
        from .. import _checks

        if spec is not None and speed_rps is not None:
            raise ValueError("--speed-rps and --speed-profile are exclusive: give one")
        if fluct_bw is not None and fluct_pct is None:
            raise ValueError("--speed-fluct-bw-hz needs --speed-fluct-pct (the fluctuation it is the bandwidth of)")
        if load_bw is not None and load_pct is None:
            raise ValueError("--load-fluct-bw-hz needs --load-fluct-pct (the fluctuation it is the bandwidth of)")
        if load_bw is not None and (load_order is not None or load_hz is not None):
            raise ValueError("--load-fluct-bw-hz applies to the random load fluctuation only, not to the sine of "
                             "--load-fluct-order / --load-fluct-hz")
        self.speed = 40.0 if speed_rps is None else speed_rps
        self.spec, self.fluct, self.seed, self.duration = spec, fluct_pct, seed, duration_s
        self.fluct_bw = 10.0 if fluct_bw is None else fluct_bw
        self.load, self.load_pct, self.load_order = load, load_pct, load_order
        self.load_hz, self.load_bw = load_hz, 10.0 if load_bw is None else load_bw
        if (load_order is not None or load_hz is not None) and load_pct is None:
            raise ValueError("--load-fluct-order / --load-fluct-hz need --load-fluct-pct")
        if load_order is not None and load_hz is not None:
            raise ValueError("--load-fluct-order and --load-fluct-hz are exclusive: give one")
        if load_pct is not None and (load_order is not None or load_hz is not None):
            _checks.number("--load-fluct-pct", load_pct, 0.0, 100.0, unit="%", note="the torque stays >= 0")
        self.table = self._table() if spec is not None and spec.startswith("table:") else None

    def _table(self):
        import numpy as np

        path = self.spec[len("table:"):]
        try:
            data = np.loadtxt(path, delimiter=",", comments="#", ndmin=2, skiprows=1)
        except (OSError, ValueError) as e:
            raise ValueError(f"--speed-profile {self.spec}: {str(e).splitlines()[0]}") from None
        if data.shape[1] < 2:
            raise ValueError(f"--speed-profile {self.spec}: needs two columns t_s,rps")
        return data[:, 0], data[:, 1]

    def _base(self, settle_s: float):
        from ..dynamics import speed as P

        if self.spec is None:
            return self.speed
        kind, _, rest = self.spec.partition(":")
        try:
            if kind == "table":
                return P.TableSpeed(*self.table)
            vals = [float(v) for v in rest.split(":")] if rest else []
            if kind == "constant" and len(vals) == 1:
                return P.ConstantSpeed(vals[0])
            if kind == "ramp" and 2 <= len(vals) <= 4:
                ramp = vals[2] if len(vals) > 2 else self.duration
                t0 = settle_s + (vals[3] if len(vals) > 3 else 0.0)
                if not ramp > 0:
                    raise ValueError(f"RAMP_S = {ramp:g} is outside its valid range (0, inf) s")
                return P.RampSpeed(vals[0], vals[1], t0, t0 + ramp)
        except ValueError as e:
            raise ValueError(f"--speed-profile {self.spec}: {e}") from None
        raise ValueError(f"--speed-profile {self.spec!r} must be constant:RPS, ramp:START_RPS:END_RPS[:RAMP_S"
                         f"[:DELAY_S]] or table:FILE.csv")

    def build(self, settle_s: float):
        from ..dynamics import speed as P

        speed = self._base(settle_s)
        if self.fluct is not None:
            try:
                speed = P.FluctuatingSpeed(speed, self.fluct, self.fluct_bw, seed=self.seed)
            except ValueError as e:
                raise ValueError(_flags(str(e), {"rms_pct": "--speed-fluct-pct", "bandwidth_hz": "--speed-fluct-bw-hz",
                                                 "base": "--speed-rps"})) from None
        load = self.load
        if self.load_pct is not None:
            try:
                if self.load_order is None and self.load_hz is None:
                    load = P.RandomLoad(self.load, self.load_pct, self.load_bw, seed=self.seed)
                else:
                    load = P.PeriodicLoad(self.load, self.load * self.load_pct / 100.0, freq_hz=self.load_hz,
                                          order=self.load_order)
            except ValueError as e:
                raise ValueError(_flags(str(e), {"rms_pct": "--load-fluct-pct", "bandwidth_hz": "--load-fluct-bw-hz",
                                                 "mean_nm": "--load-nm", "freq_hz": "--load-fluct-hz",
                                                 "order": "--load-fluct-order"})) from None
        return speed, load


def _flags(msg: str, names: dict) -> str:
    """A constructor's message with its leading field name replaced by the option's."""
    for name, flag in names.items():
        if msg.startswith(name + " "):
            return flag + msg[len(name):]
    return msg


def _simulate_fit(params, preset, speed_rps, load_nm, load_label, draws, seed, out, plot, as_json):
    from ..calibrate import calibrated_model

    if not Path(params).is_file():
        raise ValueError(f"--params {params}: file not found")
    if load_nm is not None and load_label is not None:
        raise ValueError("--load-nm and --load-label are exclusive: give one")
    model = calibrated_model(str(params), preset)
    res = model.simulate(speed_rps, load_nm=load_nm, load_label=load_label, draws=draws, seed=seed)
    _report(res, preset, "calibrated", out, plot, as_json,
            extra={"params": str(params), "load_label": load_label}, train=model.simulator.train)
