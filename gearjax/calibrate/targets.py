"""Measured targets: loading and validating the table, and its arrays per operating point.

Table: one row per (speed, load, channel) record; columns a speed (one of
`SPEED_COLUMNS`) [rps], `load_nm` [N m] and/or `load_label`, `channel`, `rms_g` > 0 and
optionally `amp_o<K>` [g] (the amplitude at input-shaft order K). Repeats of a
(speed, load label, channel) are averaged in log (a geometric mean).
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np
import pandas as pd

from .._checks import fmt, range_text

__all__ = ["SPEED_COLUMNS", "load_measured", "Targets"]

SPEED_COLUMNS = ("nominal_speed_hz", "speed_rps", "speed_hz")


def _read(table) -> pd.DataFrame:
    if isinstance(table, (str, Path)):
        p = Path(table)
        if not p.is_file():
            raise FileNotFoundError(f"measured table not found: {p}")
        return pd.read_csv(p, comment="#")
    if isinstance(table, pd.DataFrame):
        return table.copy()
    raise ValueError(f"measured must be a CSV path or a DataFrame, got {type(table).__name__}")


def _check_column(df: pd.DataFrame, col: str, lo_open: bool, unit: str = "") -> None:
    """Numeric column with every value finite and > 0 (lo_open) or >= 0."""
    df[col] = pd.to_numeric(df[col], errors="coerce")
    v = df[col].to_numpy(float)
    bad = ~np.isfinite(v) | ((v <= 0) if lo_open else (v < 0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        u = f" {unit}" if unit else ""
        raise ValueError(f"measured table: {col} = {fmt(df[col].iloc[i])} (row {df.index[i]}) is outside its "
                         f"valid range {range_text(0, None, lo_open=lo_open)}{u}")


def _geometric_mean(v) -> float:
    return float(np.exp(np.mean(np.log(v))))


def load_measured(table: Union[str, Path, pd.DataFrame], channels: Optional[Sequence[str]] = None,
                  orders: Sequence[float] = ()) -> pd.DataFrame:
    """Validated measured table (path or DataFrame), one row per (speed_rps, load_label,
    channel), sorted; the speed column is renamed speed_rps; a missing load_label is
    made from load_nm ("5Nm")."""
    df = _read(table)
    sc = next((c for c in SPEED_COLUMNS if c in df.columns), None)
    if sc is None:
        raise ValueError(f"measured table: missing column speed (one of {', '.join(SPEED_COLUMNS)})")
    for c in ("channel", "rms_g"):
        if c not in df.columns:
            raise ValueError(f"measured table: missing column {c!r}")
    if "load_nm" not in df.columns and "load_label" not in df.columns:
        raise ValueError("measured table: missing column load (load_nm or load_label)")
    if len(df) == 0:
        raise ValueError("measured table: no rows")
    df = df.rename(columns={sc: "speed_rps"})
    _check_column(df, "speed_rps", lo_open=True, unit="rps")
    _check_column(df, "rms_g", lo_open=True, unit="g")
    if "load_nm" in df.columns:
        _check_column(df, "load_nm", lo_open=False, unit="N m")
    if "load_label" not in df.columns:
        df["load_label"] = [f"{v:g}Nm" for v in df["load_nm"]]
    df["load_label"] = df["load_label"].astype(str)
    df["channel"] = df["channel"].astype(str)
    if channels is not None:
        missing = sorted(set(channels) - set(df["channel"]))
        if missing:
            raise ValueError(f"measured table: channel {missing[0]!r} has no rows")
        df = df[df["channel"].isin(channels)]
    agg = {"rms_g": _geometric_mean}
    for k in orders:
        c = f"amp_o{k:g}"
        if c not in df.columns:
            raise ValueError(f"measured table: missing column {c!r} (order target {k:g})")
        _check_column(df, c, lo_open=True, unit="g")
        agg[c] = _geometric_mean
    if "load_nm" in df.columns:
        agg["load_nm"] = "mean"
    return df.groupby(["speed_rps", "load_label", "channel"], sort=True).agg(agg).reset_index()


@dataclasses.dataclass(frozen=True)
class Targets:
    """The validated table as arrays over operating points (speed, load label) x channels.

    log_rms: (P, C) log measured RMS, NaN where absent; log_amp: (P, C, O) log order
    amplitudes; point_speed / point_label: indices into speeds / labels per point;
    loads: (P,) brake torque [N m] per point, or None when the torques are free;
    rms_without: the orders whose lines log_rms leaves out (sqrt(RMS^2 - sum A^2 / 2)).
    """

    table: pd.DataFrame
    channels: tuple
    orders: tuple
    speeds: tuple
    labels: tuple
    points: pd.DataFrame
    log_rms: np.ndarray
    log_amp: np.ndarray
    point_speed: np.ndarray
    point_label: np.ndarray
    loads: Optional[np.ndarray]
    rms_without: tuple = ()

    @classmethod
    def from_table(cls, df: pd.DataFrame, channels: tuple, orders: tuple = (), torques: Optional[dict] = None,
                   free_torque: bool = False, rms_without: tuple = ()) -> "Targets":
        """df: a `load_measured` table; torques: N m per label (used when the table has no
        load_nm and the torques are not free); rms_without: orders (of `orders`) whose
        lines (0-peak amplitude A: mean square A^2 / 2) are taken out of the RMS."""
        df = df[df["channel"].isin(channels)].reset_index(drop=True)
        speeds = tuple(sorted(set(float(s) for s in df["speed_rps"])))
        labels = tuple(sorted(set(df["load_label"])))
        points = (df[["speed_rps", "load_label"]].drop_duplicates().sort_values(["speed_rps", "load_label"])
                  .reset_index(drop=True))
        pidx = {(float(r.speed_rps), r.load_label): i for i, r in points.iterrows()}
        log_rms = np.full((len(points), len(channels)), np.nan)
        log_amp = np.full((len(points), len(channels), len(orders)), np.nan)
        for _, r in df.iterrows():
            i, c = pidx[(float(r.speed_rps), r.load_label)], channels.index(r.channel)
            ms = r.rms_g ** 2 - sum(r[f"amp_o{k:g}"] ** 2 / 2 for k in rms_without)
            if ms <= 0:
                raise ValueError(f"rms_without_orders: the lines of orders {', '.join(f'{k:g}' for k in rms_without)} "
                                 f"carry all of rms_g = {r.rms_g:g} g ({r.speed_rps:g} rps, {r.load_label}, "
                                 f"{r.channel}); the RMS without them is not positive")
            log_rms[i, c] = 0.5 * math.log(ms)
            log_amp[i, c] = [math.log(r[f"amp_o{k:g}"]) for k in orders]
        return cls(table=df, channels=tuple(channels), orders=tuple(orders), speeds=speeds, labels=labels,
                   points=points, log_rms=log_rms, log_amp=log_amp,
                   point_speed=np.array([speeds.index(float(s)) for s in points["speed_rps"]]),
                   point_label=np.array([labels.index(lab) for lab in points["load_label"]]),
                   loads=None if free_torque else _point_loads(df, points, labels, torques),
                   rms_without=tuple(float(k) for k in rms_without))

    def torque_start(self, torques: Optional[dict] = None) -> dict:
        """torque_<label> -> start [N m]: torques, else the mean load_nm of the label."""
        out = {}
        for lab in self.labels:
            tq = (torques or {}).get(lab)
            if tq is None and "load_nm" in self.table.columns:
                tq = float(self.table.loc[self.table["load_label"] == lab, "load_nm"].mean())
            if tq is not None and tq > 0:
                out[f"torque_{lab}"] = float(tq)
        return out


def _point_loads(df, points, labels, torques) -> np.ndarray:
    if "load_nm" in df.columns:
        lm = df.groupby(["speed_rps", "load_label"])["load_nm"].mean()
        return np.array([lm[(float(r.speed_rps), r.load_label)] for _, r in points.iterrows()])
    tq = torques or {}
    missing = [lab for lab in labels if lab not in tq]
    if missing:
        raise ValueError(f"torques: no torque for load label {missing[0]!r} (give torques or free torque)")
    return np.array([float(tq[lab]) for lab in points["load_label"]])
