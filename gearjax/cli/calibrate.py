"""`gearjax calibrate`: fit damping, error scales, gains (and torques) to a measured RMS table."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from .app import JsonOpt, echo_json, app


def _parse_torques(items):
    out = {}
    for it in items or []:
        if "=" not in it:
            raise ValueError(f"torque = {it!r} must be LABEL=NM")
        k, v = it.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise ValueError(f"torque = {it!r}: {v!r} is not a number") from None
    return out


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


@app.command()
def calibrate(measured: Path = typer.Option(..., "--measured", help="CSV: speed, load_nm/load_label, channel, rms_g [, amp_oK]."),
              preset: str = typer.Option("khk", "--preset", help="Train preset."),
              free: str = typer.Option("damping,error_scale,gain", "--free",
                                       help="Comma list of: damping, error_scale, f_Ha, f_f, random, gain, torque."),
              out: Path = typer.Option(..., "--out", help="Fit JSON."),
              plot: Optional[Path] = typer.Option(None, "--plot", help="PNG: measured vs fitted."),
              torque: Optional[List[str]] = typer.Option(None, "--torque", help="LABEL=NM per load label (repeat)."),
              channels: Optional[str] = typer.Option(None, "--channels", help="Comma list of channels."),
              orders: Optional[str] = typer.Option(None, "--orders", help="Comma list of order targets (amp_oK)."),
              grade: int = typer.Option(7, "--grade"), fs_hz: float = typer.Option(40_000.0, "--fs"),
              duration_s: float = typer.Option(0.04, "--duration"), settle_s: float = typer.Option(0.04, "--settle"),
              draws: int = typer.Option(2, "--draws"), seed: int = typer.Option(0, "--seed"),
              method: str = typer.Option("profile", "--method", help="adam | lbfgs | profile."),
              max_iter: int = typer.Option(100, "--max-iter"),
              as_json: bool = JsonOpt):
    """Calibrate a preset to measured RMS levels; writes the fit JSON."""
    from ..calibrate import CalibrationConfig, calibrate as _cal

    fr = tuple(s.strip() for s in free.split(",") if s.strip())
    if not fr:
        raise ValueError("free: no parameter given")
    cfg = CalibrationConfig(preset=preset, free=fr, grade=grade, fs_hz=fs_hz, duration_s=duration_s,
                            settle_s=settle_s, draws=draws, seed=seed, method=method, max_iter=max_iter,
                            torques=_parse_torques(torque) or None,
                            channels=tuple(c.strip() for c in channels.split(",")) if channels else None,
                            orders=tuple(float(o) for o in orders.split(",")) if orders else (),
                            progress=not as_json)
    res = _cal(measured, cfg)
    res.save(out)
    if plot is not None:
        plot_fit(res.residuals, plot)
    summary = {"out": str(out), "values": res.values, "std_errors": res.std_errors, "loss": res.loss,
               "metrics": res.metrics, "hessian_condition": res.hessian_condition, "n_solves": res.n_solves,
               "wall_s": res.wall_s, "iterations": res.iterations}
    if as_json:
        echo_json(summary)
        return
    typer.echo(f"fit written to {out}: loss {res.loss:.4g}, mean |log err| {res.metrics['mean_abs_log_error']:.4f}, "
               f"{res.n_solves} solves, {res.wall_s:.1f} s")
    for n in res.names:
        typer.echo(f"  {n:20s} {res.values[n]:.5g} +- {res.std_errors[n]:.2g}")
