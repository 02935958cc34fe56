"""Reader for the PHM Society 2009 Data Challenge gearbox records (helical set).

Each record (``helical 1_30hz_High_1.zip`` etc., one text file inside) holds three
columns sampled synchronously at 66 666.67 Hz (200 kHz / 3) for ~4 s:
input-side accelerometer (V), output-side accelerometer (V), tachometer (V).
Accelerometers are Endevco 6259M31, 10 mV/g; the tachometer gives 10 pulses per
input-shaft revolution.  Source: PHM Society 2009 Data Challenge, "apparatus" page
(VidData.htm in the shared data folder).

Helical gearbox: input shaft 16 T meshes 48 T on the idler (intermediate) shaft;
idler 24 T meshes 40 T on the output shaft.  In input-shaft orders: input mesh =
16, idler speed = 1/3, idler (second) mesh = 24/3 = 8, output speed = 0.2
(input/output speed ratio 5).  "helical 1" is the all-healthy case.

Sample-rate check against the data: 266 656 samples / 66 666.67 Hz = 3.9998 s
(the documented 4 s acquisition), and the tachometer then gives 29.93 Hz for the
30 Hz "High" runs (99.8 % of nominal, i.e. a plausible induction-motor slip);
any other plausible rate (50 or 100 kHz) would give 5.3 s / 2.7 s records and
speeds 25 % off nominal.
"""
from __future__ import annotations

import io
import re
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from ..signals import tach_edges

FS_HZ = 200000.0 / 3.0            # sample rate, Hz
SENSITIVITY_V_PER_G = 0.010       # Endevco 6259M31, 10 mV/g
G0 = 9.80665                      # standard gravity, m/s^2 (for users converting g -> SI)
PULSES_PER_REV = 10               # tachometer pulses per input-shaft revolution
TEETH = {"input": 16, "idler_in": 48, "idler_out": 24, "output": 40}
INPUT_MESH_ORDER = TEETH["input"]                                   # 16
IDLER_SPEED_RATIO = TEETH["input"] / TEETH["idler_in"]              # 1/3
IDLER_MESH_ORDER = TEETH["idler_out"] * IDLER_SPEED_RATIO           # 8
OUTPUT_SPEED_RATIO = IDLER_SPEED_RATIO * TEETH["idler_out"] / TEETH["output"]  # 0.2
INPUT_TO_OUTPUT_RATIO = 1.0 / OUTPUT_SPEED_RATIO                    # 5

_NAME_RE = re.compile(r"^(?P<case>.+?)_(?P<speed>\d+(?:\.\d+)?)hz_(?P<load>high|low)_(?P<rep>\d+)$",
                      re.IGNORECASE)


class PHM09FormatError(ValueError):
    """A PHM09 record is missing, truncated, malformed or has no tachometer pulses."""


def parse_name(path) -> dict:
    """Case, nominal speed (Hz), load label and repeat parsed from a record name.

    ``"helical 1_30hz_High_1.zip"`` -> case "helical 1", 30.0 Hz, "High", 1.
    Unrecognised names give NaN / "" / -1.
    """
    stem = Path(path).name
    for suf in (".zip", ".txt", ".csv"):
        if stem.lower().endswith(suf):
            stem = stem[: -len(suf)]
    m = _NAME_RE.match(stem)
    if m is None:
        return {"case": "", "nominal_speed_hz": float("nan"), "load_label": "", "repeat": -1, "run": stem}
    return {"case": m["case"], "nominal_speed_hz": float(m["speed"]),
            "load_label": m["load"].capitalize(), "repeat": int(m["rep"]), "run": stem}


def _read_bytes(path: Path) -> bytes:
    if path.suffix.lower() != ".zip":
        return path.read_bytes()
    try:
        with zipfile.ZipFile(path) as z:
            names = [n for n in z.namelist() if not n.endswith("/")]
            if len(names) != 1:
                raise PHM09FormatError(f"{path.name}: expected one file in the zip, found {len(names)}")
            return z.read(names[0])
    except PHM09FormatError:
        raise
    except Exception as e:       # BadZipFile, EOFError, zlib.error on truncated/corrupt zips
        raise PHM09FormatError(f"{path.name}: unreadable or truncated zip ({type(e).__name__}: {e})") from e


def _parse_columns(raw: bytes, name: str) -> np.ndarray:
    """(n, 3) float64 array from whitespace- or comma-separated text (numpy's C
    parser)."""
    head = raw[:4096].split(b"\n", 1)[0]
    delim = "," if b"," in head else None        # None = any whitespace
    if not raw.strip():
        raise PHM09FormatError(f"{name}: file is empty")
    try:
        d = np.loadtxt(io.BytesIO(raw), delimiter=delim, dtype=np.float64, ndmin=2)
    except ValueError as e:                      # ragged rows, non-numeric fields
        why = str(e).splitlines()[0].split(";")[0]
        raise PHM09FormatError(f"{name}: malformed or truncated data ({why})") from None
    if d.shape[1] != 3:
        raise PHM09FormatError(f"{name}: expected 3 columns (input, output, tach), found {d.shape[1]}")
    bad = ~np.isfinite(d).all(axis=1)
    if bad.any():
        raise PHM09FormatError(f"{name}: {int(bad.sum())} non-finite row(s), "
                               f"first at data line {int(np.argmax(bad)) + 1}")
    return d


def measured_speed(tach, fs_hz: float = FS_HZ, pulses_per_rev: int = PULSES_PER_REV) -> tuple[float, float]:
    """Input-shaft speed (rps) from the tach: (pulse count / duration between first and
    last rising edge, mean of the per-pulse instantaneous speeds).  Raises ValueError
    with fewer than two pulses."""
    return _speeds_from_edges(tach_edges(tach, fs_hz), pulses_per_rev)


def _speeds_from_edges(te: np.ndarray, pulses_per_rev: int) -> tuple[float, float]:
    if te.size < 2:
        raise ValueError(f"tachometer has {te.size} rising edge(s); need at least 2")
    count = (te.size - 1) / pulses_per_rev / (te[-1] - te[0])
    inst = 1.0 / (pulses_per_rev * np.diff(te))
    return float(count), float(inst.mean())


def load_run(path) -> xr.Dataset:
    """Load one PHM09 record (the .zip or its extracted .txt) as an xarray.Dataset.

    Variables ``input`` and ``output`` are accelerations in g (V / 0.010 V/g, DC
    offset kept), ``tach`` in V; coordinate ``time`` in s.  Attributes: fs_hz,
    measured_input_speed_hz (tach pulse count / duration), mean_instantaneous_speed_hz,
    nominal_speed_hz, load_label, repeat, case, run, source_file, n_tach_pulses,
    sensitivity_v_per_g, pulses_per_rev and gear data.  Malformed, truncated,
    wrong-column-count or pulse-less files raise :class:`PHM09FormatError`
    (a ValueError) naming the file.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"PHM09 record not found: {path}")
    d = _parse_columns(_read_bytes(path), path.name)
    if d.shape[0] < 2:
        raise PHM09FormatError(f"{path.name}: only {d.shape[0]} data row(s)")
    edges = tach_edges(d[:, 2], FS_HZ)
    try:
        speed_count, speed_mean = _speeds_from_edges(edges, PULSES_PER_REV)
    except ValueError as e:
        raise PHM09FormatError(f"{path.name}: {e}") from None
    n_pulses = int(edges.size)
    info = parse_name(path)
    t = np.arange(d.shape[0]) / FS_HZ
    acc = {"units": "g", "long_name": "", "sensitivity_v_per_g": SENSITIVITY_V_PER_G}
    ds = xr.Dataset(
        {"input": ("time", d[:, 0] / SENSITIVITY_V_PER_G, {**acc, "long_name": "input-side accelerometer"}),
         "output": ("time", d[:, 1] / SENSITIVITY_V_PER_G, {**acc, "long_name": "output-side accelerometer"}),
         "tach": ("time", d[:, 2], {"units": "V", "long_name": "tachometer, 10 pulses/rev of input shaft"})},
        coords={"time": ("time", t, {"units": "s"})},
    )
    ds.attrs.update(
        fs_hz=FS_HZ, measured_input_speed_hz=speed_count, mean_instantaneous_speed_hz=speed_mean,
        n_tach_pulses=n_pulses, nominal_speed_hz=info["nominal_speed_hz"], load_label=info["load_label"],
        repeat=info["repeat"], case=info["case"], run=info["run"], source_file=path.name,
        units="input/output: g (1 g = 9.80665 m/s^2); tach: V; time: s",
        sensitivity_v_per_g=SENSITIVITY_V_PER_G, pulses_per_rev=PULSES_PER_REV,
        gear_teeth="input 16 : idler 48, idler 24 : output 40",
        input_mesh_order=float(INPUT_MESH_ORDER), idler_mesh_order=float(IDLER_MESH_ORDER),
        output_speed_ratio=OUTPUT_SPEED_RATIO,
    )
    return ds


# --------------------------------------------------------------------------- summary table
TABLE_ORDERS = (8, 16, 24, 32, 40, 48)   # input-shaft orders tabulated (idler mesh x1..6)
TABLE_SAMPLES_PER_REV = 1024


def amp_column(order: int, side: int = 0) -> str:
    """Column name for the amplitude at ``order`` + ``side`` input-shaft orders."""
    return f"amp_o{order}" + ("" if side == 0 else f"_{'m' if side < 0 else 'p'}{abs(side)}")


def measured_table(path=None) -> pd.DataFrame:
    """The shipped summary table (`phm09_measured.csv`, or `path`) with each first-sideband
    column also named by its order (amp_o8_m1 -> amp_o7, amp_o16_p1 -> amp_o17): the
    amp_o<K> form that `gearjax.calibrate` reads as order targets."""
    df = pd.read_csv(Path(__file__).with_name("phm09_measured.csv") if path is None else path, comment="#")
    ren = {}
    for k in TABLE_ORDERS:
        for side in (-1, 1):
            if amp_column(k, side) in df.columns:
                ren[amp_column(k, side)] = f"amp_o{k + side}"
    return df.rename(columns=ren)


def summarise_run(ds: xr.Dataset, *, orders=TABLE_ORDERS,
                  samples_per_rev: int = TABLE_SAMPLES_PER_REV) -> list[dict]:
    """One table row per accelerometer channel of a loaded run.

    rms_g is the AC RMS (mean removed) of the raw record in g.  Amplitudes (g, 0-peak)
    are read from the rectangular-window order spectrum of the whole-revolution,
    tach-resampled signal (``samples_per_rev`` per input revolution) at each
    input-shaft ``order`` and its +-1 order sidebands.
    """
    from .. import signals as S

    base = {"run": ds.attrs["run"], "nominal_speed_hz": ds.attrs["nominal_speed_hz"],
            "load_label": ds.attrs["load_label"], "repeat": ds.attrs["repeat"],
            "measured_input_speed_hz": ds.attrs["measured_input_speed_hz"]}
    rows = []
    for ch in ("input", "output"):
        x = ds[ch].values
        r = S.angular_resample(x, ds.attrs["fs_hz"], tach=ds["tach"].values,
                               pulses_per_rev=int(ds.attrs["pulses_per_rev"]),
                               samples_per_rev=samples_per_rev)
        o, a = S.order_spectrum(r.x, samples_per_rev)
        row = {**base, "channel": ch, "rms_g": S.rms(x)}
        for k in orders:
            for side in (0, -1, 1):
                row[amp_column(k, side)] = float(a[int(np.argmin(np.abs(o - (k + side))))])
        rows.append(row)
    return rows


def infer_relative_torque(table: pd.DataFrame) -> pd.Series:
    """Relative load torque per row from the induction-motor speed droop.

    Assumptions: the drive is open-loop V/f at an electrical frequency that makes the
    synchronous shaft speed equal the nominal speed in the file name; the motor works
    in the linear part of its torque-slip curve, where torque is proportional to the
    slip frequency (nominal - measured speed, Hz) at constant V/f (e.g. Chapman,
    Electric Machinery Fundamentals, 5th ed., s. 6.9).  For each nominal speed the
    label with the larger mean slip gets 1.0 and the other slip_other/slip_heavy.
    Friction and windage are included in the estimated torque.
    """
    slip = table["nominal_speed_hz"] - table["measured_input_speed_hz"]
    per_level = slip.groupby([table["nominal_speed_hz"], table["load_label"]]).mean()
    heavy = per_level.groupby(level=0).transform("max")
    rel = (per_level / heavy).rename("inferred_relative_torque")
    keys = pd.MultiIndex.from_arrays([table["nominal_speed_hz"], table["load_label"]])
    return pd.Series(rel.reindex(keys).to_numpy(), index=table.index, name="inferred_relative_torque")
