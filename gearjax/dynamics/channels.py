"""Output channels of a simulation: the acceleration rows of the linear channels
(`channel_rows`), the special channels (speeds, mesh forces, DTE, tach) and the simulated
tachometer (`tach_voltage`)."""
from __future__ import annotations

from typing import Sequence

import jax.numpy as jnp
import numpy as np

from .train import TrainConfig

__all__ = ["G_ACC", "TACH_VOLTS", "TACH_CHANNELS", "channel_rows", "tach_voltage"]

G_ACC = 9.81   # m/s^2 per g, as the group's model
TACH_VOLTS = 5.0   # high level of the simulated tachometer [V] (TTL-like optical tach)
TACH_CHANNELS = ("tach", "tach_out")


def channel_rows(train: TrainConfig, names: Sequence[str]) -> tuple[dict, tuple]:
    """Rows (n,) mapping accelerations to each linear channel, and the special channels."""
    dn = train.dof_names
    n = len(dn)
    wheels = train.wheel_names
    first, last = train.input_wheel, train.output_wheel

    def row(entries):
        r = np.zeros(n)
        for d, v in entries:
            r[dn.index(d)] = v
        return r

    rows = {}
    for d, ch in (("y", "vertical"), ("x", "horizontal"), ("z", "axial")):
        rows[ch] = row([(f"{d}_{w}", 1.0 / G_ACC) for w in wheels])
    for w in wheels:
        for d in ("x", "y", "z"):
            rows[f"{d}_{w}"] = row([(f"{d}_{w}", 1.0 / G_ACC)])
    for d in dn:
        rows[f"acc_{d}"] = row([(d, 1.0)])                 # SI: m/s^2 or rad/s^2
    rows["input"] = rows[f"y_{first}"]
    rows["output"] = rows[f"y_{last}"]
    special = ({"speed_in", "speed_out", *TACH_CHANNELS} | {f"mesh_force_{j}" for j in range(len(train.stages))}
               | {f"dte_{j}" for j in range(len(train.stages))})
    if len(names) == 0:
        raise ValueError("channels is empty; give at least one channel (e.g. 'vertical')")
    for nm in names:
        if nm not in rows and nm not in special:
            raise ValueError(f"channels: unknown channel {nm!r}; valid: {', '.join(sorted(set(rows) | special))}")
    if len(set(names)) != len(names):
        raise ValueError(f"channels has duplicates: {list(names)}")
    return rows, tuple(special)


def tach_voltage(rev, rate_rps, pulses_per_rev: int, fs_hz: float):
    """A 0/5 V square tachometer (duty 50 %) of a shaft at rev(t) [rev] turning at
    rate_rps(t) [rps], sampled at fs_hz: rising edges where pulses_per_rev * rev crosses
    an integer, falling edges half a pulse later. Each transition is a linear ramp two
    samples wide centred on the crossing (a sensor's finite rise time), so the linear
    interpolation of `gearjax.signals.tach_edges` recovers the crossing instant to within
    the angle's curvature over a sample (a hard step would quantise it to +-0.5 sample)."""
    p = pulses_per_rev * rev
    u = p - jnp.floor(p)                                   # pulse phase in [0, 1)
    d_rise = jnp.where(u < 0.5, u, u - 1.0)                # pulse cycles from the nearest rising edge
    w = 2.0 * pulses_per_rev * jnp.maximum(jnp.abs(rate_rps), 1e-12) / fs_hz   # cycles in two samples
    rise = jnp.clip(d_rise / w + 0.5, 0.0, 1.0)
    fall = jnp.clip(0.5 - (u - 0.5) / w, 0.0, 1.0)
    return TACH_VOLTS * jnp.where(jnp.abs(d_rise) <= 0.25, rise, fall)
