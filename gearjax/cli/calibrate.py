"""`gearjax calibrate`: fit damping, error scales, gains (and torques, noise floors) to a
measured RMS table; writes the fit JSON that `gearjax simulate --params` reads."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from .app import JsonOpt, app, echo_json
from .paths import check_outputs

__all__ = ["calibrate", "plot_fit"]

_MEASURED_HELP = ("CSV, one row per record and channel: the input-shaft speed [rps = Hz] in a column named "
                  "nominal_speed_hz, speed_rps or speed_hz; load_nm [N m] and/or load_label; channel; rms_g [g] > 0; "
                  "optional amp_o<K> [g] (order K amplitude).")


def _parse_pairs(items, flag: str, form: str) -> dict:
    """Repeated `flag` KEY=NUMBER items -> {key: float} (form: the usage shown on error)."""
    out = {}
    for it in items or []:
        if "=" not in it:
            raise ValueError(f"{flag} {it!r} must be {form}")
        k, v = it.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise ValueError(f"{flag} {it!r}: {v!r} is not a number") from None
    return out


def _split(text: Optional[str]) -> tuple:
    return tuple(s.strip() for s in (text or "").split(",") if s.strip())


def _orders(text: Optional[str]) -> tuple:
    try:
        return tuple(float(o) for o in _split(text))
    except ValueError:
        raise ValueError(f"--orders {text!r} must be a comma list of numbers") from None


def plot_fit(residuals, path) -> None:
    """Measured vs fitted RMS per point (log axes), saved atomically."""
    from matplotlib.figure import Figure

    from .._io import save_figure

    fig = Figure(figsize=(5, 4.5), constrained_layout=True)
    ax = fig.subplots()
    for ch, d in residuals.groupby("channel"):
        ax.loglog(d["measured_rms_g"], d["fitted_rms_g"], "o", label=ch)
        for _, r in d.iterrows():
            ax.annotate(f"{r.speed_rps:g}/{r.load_label}", (r.measured_rms_g, r.fitted_rms_g), fontsize=6)
    lo = min(residuals["measured_rms_g"].min(), residuals["fitted_rms_g"].min()) * 0.8
    hi = max(residuals["measured_rms_g"].max(), residuals["fitted_rms_g"].max()) * 1.25
    ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
    ax.set_xlabel("measured RMS [g]")
    ax.set_ylabel("fitted RMS [g]")
    ax.legend()
    save_figure(fig, path)


def _check_measured(path: Path, cfg) -> None:
    """Read and check the --measured table before any fitting: one line naming the option
    and the problem (missing, empty, not a CSV, a column missing or out of range)."""
    from ..calibrate.targets import load_measured

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"--measured {path}: file not found")
    if path.stat().st_size == 0:
        raise ValueError(f"--measured {path}: the file is empty (expected a CSV table with a header row)")
    try:
        load_measured(path, channels=cfg.channels, orders=cfg.orders)
    except (ValueError, OSError, KeyError) as e:      # pandas' parser errors are ValueErrors
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        if msg.startswith("measured table: "):
            msg = msg[len("measured table: "):]
        elif msg.startswith("No columns to parse"):
            msg = "no columns (expected a CSV table with a header row)"
        raise ValueError(f"--measured {path}: {msg}") from None


@app.command()
def calibrate(measured: Path = typer.Option(..., "--measured", help=_MEASURED_HELP),
              preset: str = typer.Option("khk", "--preset", help="Train preset."),
              free: str = typer.Option("damping,error_scale,gain", "--free",
                                       help="Comma list of: damping, error_scale, f_Ha, f_f, random, gain, torque, "
                                            "noise, path (a transmission-path resonance per channel)."),
              out: Path = typer.Option(..., "--out", help="Fit JSON (written atomically)."),
              plot: Optional[Path] = typer.Option(None, "--plot", help="PNG: measured vs fitted."),
              torque: Optional[List[str]] = typer.Option(None, "--torque", help="LABEL=NM per load label (repeat)."),
              hold_torque: Optional[str] = typer.Option(None, "--hold-torque",
                                                        help="Comma list of labels whose --torque stays fixed "
                                                             "when torque is free."),
              geometry: Optional[List[str]] = typer.Option(None, "--geometry",
                                                           help="FIELD=VALUE on every stage (repeat): module_mm, "
                                                                "helix_angle_deg, face_width_mm, pressure_angle_deg."),
              oversample: int = typer.Option(1, "--oversample", help="Integrate q x finer, low-pass (anti-alias)."),
              channels: Optional[str] = typer.Option(None, "--channels", help="Comma list of channels."),
              orders: Optional[str] = typer.Option(None, "--orders", help="Comma list of order targets (amp_oK)."),
              grade: int = typer.Option(7, "--grade", help="Quality grade of the profile errors."),
              damping_frame: Optional[str] = typer.Option(None, "--damping-frame",
                                                          help="elastic | absolute (default: the preset's)."),
              fs_hz: float = typer.Option(40_000.0, "--fs", help="Sampling rate [Hz]."),
              duration_s: float = typer.Option(0.04, "--duration", help="Kept signal [s]."),
              settle_s: float = typer.Option(0.04, "--settle", help="Discarded transient [s]."),
              draws: int = typer.Option(2, "--draws", help="Profile-error draws per point."),
              seed: int = typer.Option(0, "--seed", help="Random seed of the draws."),
              method: str = typer.Option("profile", "--method", help="The optimiser: adam | lbfgs | profile."),
              solution_method: str = typer.Option("etdrk4", "--solution-method",
                                                  help="How the basis is solved: etdrk4 | modal "
                                                       "(`gearjax info --methods`)."),
              max_iter: int = typer.Option(100, "--max-iter", help="Largest number of iterations."),
              as_json: bool = JsonOpt):
    """Calibrate a preset to measured RMS levels; writes the fit JSON."""
    from ..calibrate import CalibrationConfig, calibrate as _calibrate, jsonable

    check_outputs([("--out", out, "json"), ("--plot", plot, "figure")], [("--measured", measured)])
    cfg = CalibrationConfig(preset=preset, free=_split(free), grade=grade, damping_frame=damping_frame, fs_hz=fs_hz,
                            duration_s=duration_s, settle_s=settle_s, draws=draws, seed=seed, method=method,
                            solution_method=solution_method, max_iter=max_iter, oversample=oversample, hold_torques=_split(hold_torque),
                            geometry=_parse_pairs(geometry, "--geometry", "FIELD=VALUE (e.g. module_mm=2.5)") or None,
                            torques=_parse_pairs(torque, "--torque", "LABEL=NM") or None, channels=_split(channels) or None,
                            orders=_orders(orders), progress=not as_json).check()
    _check_measured(measured, cfg)
    res = _calibrate(measured, cfg)
    res.save(out)
    if plot is not None:
        plot_fit(res.residuals, plot)
    summary = {"out": str(out), "values": res.values, "std_errors": res.std_errors, "loss": res.loss,
               "metrics": res.metrics, "hessian_condition": res.hessian_condition, "n_solves": res.n_solves,
               "wall_s": res.wall_s, "iterations": res.iterations, "converged": res.converged}
    if as_json:
        echo_json(jsonable(summary))
        return
    typer.echo(f"fit written to {out}: loss {res.loss:.4g}, mean |log err| {res.metrics['mean_abs_log_error']:.4f}, "
               f"{res.n_solves} solves, {res.wall_s:.1f} s")
    for n in res.names:
        typer.echo(f"  {n:20s} {res.values[n]:.5g} +- {res.std_errors[n]:.2g}")
