"""Limits of a simulation request, checked on the host before anything is built or
allocated (light: no solver imports, so the command line refuses bad input quickly)."""
from __future__ import annotations

from typing import Optional

from .. import _checks
from .train import TrainConfig

__all__ = ["default_channels", "check_operating_point", "solve_bytes", "check_request_memory"]


def default_channels(train: TrainConfig) -> tuple:
    if len(train.stages) == 1:
        return ("vertical", "horizontal", "axial")
    return ("input", "output")


def check_operating_point(train: TrainConfig, fs_hz: float, speed_rps, load_nm):
    """Validate an operating point for a train sampled at fs_hz (no Simulator needed):
    speed in (0, 1000] rps, load in [0, 1e6] N m, and fs at least twice the third mesh
    harmonic of the first stage. speed_rps / load_nm: numbers, or a `SpeedProfile` /
    `LoadProfile` (`gearjax.dynamics.speed`), whose whole range (max speed, min and max
    torque) is checked. Returns (speed, load): floats, or the profiles themselves."""
    speed, top = _speed(speed_rps)
    load = _load(load_nm)
    f_mesh = top * train.stages[0].geometry.teeth_pinion
    if fs_hz < 6 * f_mesh:
        at = f"at {top:g} rps" if speed is not speed_rps else f"at the profile's maximum speed {top:g} rps"
        raise ValueError(f"fs_hz = {fs_hz:g} is outside its valid range [{6 * f_mesh:g}, inf) Hz "
                         f"(twice the third mesh harmonic {at})")
    return speed, load


def _speed(v):
    """(v validated, its maximum [rps]): a number or a SpeedProfile."""
    if _is_profile(v, "SpeedProfile"):
        lo, hi = v.bounds_rps()
        _checks.number("speed_rps (profile minimum)", lo, 0.0, 1000.0, lo_open=True, unit="rps")
        _checks.number("speed_rps (profile maximum)", hi, 0.0, 1000.0, lo_open=True, unit="rps")
        return v, hi
    s = _checks.number("speed_rps", v, 0.0, 1000.0, lo_open=True, unit="rps")
    return s, s


def _load(v):
    if _is_profile(v, "LoadProfile"):
        lo, hi = v.bounds_nm()
        _checks.number("load_nm (profile minimum)", lo, 0.0, 1e6, unit="N m")
        _checks.number("load_nm (profile maximum)", hi, 0.0, 1e6, unit="N m")
        return v
    return _checks.number("load_nm", v, 0.0, 1e6, unit="N m")


def _is_profile(v, cls: str) -> bool:
    """Whether v is a speed.<cls> (imported only when v is not a plain number)."""
    if isinstance(v, (int, float)) or v is None:
        return False
    from . import speed

    return isinstance(v, getattr(speed, cls))


def solve_bytes(n_dof: int, n_out: int, n_channels: int) -> int:
    """Memory one draw's solve holds [bytes]: saved states (2n), accelerations (n) and
    channels per kept sample, float64, x2 for XLA's temporaries."""
    return 2 * 8 * n_out * (3 * n_dof + n_channels)


def check_request_memory(n_dof: int, n_out: int, n_channels: int, draws: int, batch: Optional[int] = None,
                         available: Optional[int] = None) -> None:
    """Refuse, before any computation, a request whose signals (draws x channels x samples,
    float64) plus one batch's solves (`solve_bytes`) cannot fit in 80 % of the available
    memory."""
    from .._resources import available_memory_bytes

    batch = draws if batch is None else min(batch, draws)
    avail = 0.8 * (available_memory_bytes() if available is None else available)
    per_out = 8 * n_out * n_channels
    per_solve = solve_bytes(n_dof, n_out, n_channels)
    need = draws * per_out + batch * per_solve
    if need > avail:
        fit = int((avail - batch * per_solve) // per_out) if batch < draws else int(avail // (per_out + per_solve))
        raise ValueError(f"draws = {draws} is outside its valid range [1, {max(fit, 1)}] for this machine's "
                         f"memory ({need / 2**30:.3g} GiB needed, {avail / 2**30:.3g} GiB usable); "
                         f"stream large requests through `gearjax dataset`")
