"""Tests for the PHM09 reader and the committed measured table."""
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gearjax.data import phm09
from gearjax.data.phm09 import PHM09FormatError, load_run

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
DATA = SHARED / "data" / "phm09-helical1"
CSV = Path(__file__).resolve().parents[1] / "gearjax" / "data" / "phm09_measured.csv"
RUN = "helical 1_30hz_High_1"


@pytest.fixture(scope="module")
def data_dir():
    if not DATA.is_dir() or not any(DATA.glob("*.zip")):
        pytest.skip(f"PHM09 data not available under {DATA}")
    return DATA


@pytest.fixture(scope="module")
def run30(data_dir):
    return load_run(data_dir / f"{RUN}.zip")


@pytest.fixture(scope="module")
def table():
    return pd.read_csv(CSV, comment="#")


# ----------------------------------------------------------------- small synthetic files
def _synthetic_rows(n=3000, fs=phm09.FS_HZ, speed=30.0, pulses=True):
    t = np.arange(n) / fs
    inp = 0.02 + 0.003 * np.sin(2 * np.pi * 16 * speed * t)
    out = 0.001 * np.cos(2 * np.pi * 8 * speed * t)
    if pulses:
        tach = np.where((speed * phm09.PULSES_PER_REV * t) % 1.0 < 0.5, 4.9, -0.6)
    else:
        tach = np.full(n, 0.05)
    return np.column_stack([inp, out, tach])


def _write_txt(path, rows, sep="  "):
    path.write_text("\n".join(sep.join(f"{v:.7e}" for v in r) for r in rows) + "\n")
    return path


def test_synthetic_txt_zip_and_comma_files_load(tmp_path):
    rows = _synthetic_rows()
    txt = _write_txt(tmp_path / "helical 1_30hz_Low_2.txt", rows)
    zp = tmp_path / "helical 1_30hz_Low_2.zip"
    with zipfile.ZipFile(zp, "w", zipfile.ZIP_DEFLATED) as z:
        z.write(txt, txt.name)
    csv = _write_txt(tmp_path / "x_45hz_High_1.csv", rows, sep=",")
    for p in (txt, zp, csv):
        ds = load_run(p)
        np.testing.assert_allclose(ds["input"].values, rows[:, 0] / 0.010, rtol=1e-6)
        np.testing.assert_allclose(ds["tach"].values, rows[:, 2], rtol=1e-6)
        assert ds["input"].attrs["units"] == "g"
        assert ds["time"].values[1] == pytest.approx(1.5e-5)
        # square tach at 300 pulses/s: 30 Hz shaft (edge quantisation < 1 sample)
        assert ds.attrs["measured_input_speed_hz"] == pytest.approx(30.0, rel=2e-3)
    assert ds.attrs["nominal_speed_hz"] == 45.0 and ds.attrs["load_label"] == "High"
    assert load_run(zp).attrs["repeat"] == 2 and load_run(zp).attrs["case"] == "helical 1"


def test_truncated_row_names_file(tmp_path):
    p = _write_txt(tmp_path / "trunc_30hz_High_1.txt", _synthetic_rows())
    p.write_text(p.read_text()[:-20])          # cut mid-line
    with pytest.raises(PHM09FormatError, match="trunc_30hz_High_1.txt"):
        load_run(p)


def test_truncated_zip_names_file(tmp_path):
    txt = _write_txt(tmp_path / "z.txt", _synthetic_rows())
    zp = tmp_path / "cut_30hz_High_1.zip"
    with zipfile.ZipFile(zp, "w", zipfile.ZIP_DEFLATED) as z:
        z.write(txt, txt.name)
    zp.write_bytes(zp.read_bytes()[: zp.stat().st_size // 2])
    with pytest.raises(ValueError, match="cut_30hz_High_1.zip"):
        load_run(zp)


def test_malformed_text_names_file(tmp_path):
    rows = _synthetic_rows()
    lines = _write_txt(tmp_path / "tmp.txt", rows).read_text().splitlines()
    lines[100] = "  2.7e-002  abc  5.0e-002"
    p = tmp_path / "bad_30hz_High_1.txt"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(PHM09FormatError, match="bad_30hz_High_1.txt"):
        load_run(p)


@pytest.mark.parametrize("ncols", [2, 4])
def test_wrong_column_count_names_file(tmp_path, ncols):
    rows = _synthetic_rows()
    rows = rows[:, :2] if ncols == 2 else np.column_stack([rows, rows[:, 0]])
    p = _write_txt(tmp_path / f"cols{ncols}.txt", rows)
    with pytest.raises(PHM09FormatError, match=rf"cols{ncols}\.txt.*3 columns"):
        load_run(p)


def test_tach_without_pulses_names_file(tmp_path):
    p = _write_txt(tmp_path / "flat_30hz_Low_1.txt", _synthetic_rows(pulses=False))
    with pytest.raises(PHM09FormatError, match=r"flat_30hz_Low_1\.txt.*rising edge"):
        load_run(p)


def test_missing_file():
    with pytest.raises(FileNotFoundError):
        load_run("/nonexistent/helical 1_30hz_High_1.zip")


# ----------------------------------------------------------------- real data
def test_30hz_high_speed_and_rms(run30):
    ds = run30
    assert ds.sizes["time"] == 266656
    assert ds.attrs["fs_hz"] == pytest.approx(66666.6667)
    # independent tach count: raw mid-level up-crossings over the whole record
    v = ds["tach"].values
    thr = 0.5 * (v.min() + v.max())
    n_up = np.count_nonzero((v[:-1] < thr) & (v[1:] >= thr))
    assert n_up == ds.attrs["n_tach_pulses"] == 1197
    count_speed = n_up / 10 / (ds.sizes["time"] / ds.attrs["fs_hz"])
    assert ds.attrs["measured_input_speed_hz"] == pytest.approx(count_speed, abs=0.05)
    assert ds.attrs["measured_input_speed_hz"] == pytest.approx(29.930, abs=2e-3)
    assert ds.attrs["mean_instantaneous_speed_hz"] == pytest.approx(29.930, abs=2e-3)
    assert ds.attrs["nominal_speed_hz"] == 30.0 and ds.attrs["load_label"] == "High"
    assert ds.attrs["repeat"] == 1 and ds.attrs["source_file"] == f"{RUN}.zip"
    # AC RMS of the input accelerometer: 0.338552 g (std of volts / 0.010 V/g)
    from gearjax.signals import rms
    assert rms(ds["input"].values) == pytest.approx(0.338552, rel=1e-3)
    assert ds["input"].values.mean() == pytest.approx(2.1543, rel=1e-3)   # electrical offset


def test_stored_table_is_fresh(run30, table):
    """gearjax/data/phm09_measured.csv is what `scripts/make_phm09_table.py` computes now
    (a freshness check of the shipped table against the loader and summary code)."""
    want = pd.DataFrame(phm09.summarise_run(run30))
    got = table[table["run"] == RUN].reset_index(drop=True)
    assert list(got["channel"]) == ["input", "output"]
    for col in want.columns:
        if want[col].dtype.kind == "f":
            np.testing.assert_allclose(got[col], want[col], rtol=1e-6, err_msg=col)
        else:
            assert list(got[col]) == list(want[col]), col
    assert got.loc[0, "rms_g"] == pytest.approx(0.338552, rel=1e-3)
    # speeds are stored to 9 digits; slip (~0.07 Hz) amplifies their rounding ~500x
    np.testing.assert_allclose(phm09.infer_relative_torque(table), table["inferred_relative_torque"],
                               rtol=1e-5)


def test_csv_layout_and_provenance(table):
    head = [ln for ln in CSV.read_text().splitlines() if ln.startswith("#")]
    text = "\n".join(head)
    for key in ("source:", "generated:", "make_phm09_table.py", "fs_hz", "0.010 V/g", "swapped"):
        assert key in text
    assert len(table) == 24 and set(table["channel"]) == {"input", "output"}
    for k in (8, 16, 24, 32, 40, 48):
        assert {f"amp_o{k}", f"amp_o{k}_m1", f"amp_o{k}_p1"} <= set(table.columns)


def test_repeat_to_repeat_rms_within_5_percent(table):
    for (_, _, _), g in table.groupby(["nominal_speed_hz", "load_label", "channel"]):
        assert len(g) == 2
        r = g["rms_g"].to_numpy()
        assert abs(r[0] / r[1] - 1) < 0.05, g


def test_low_label_runs_slower_and_louder(table):
    """The finding documented in the CSV: 'Low' = more slip and more vibration."""
    inp = table[table["channel"] == "input"]
    m = inp.groupby(["nominal_speed_hz", "load_label"])[["measured_input_speed_hz", "rms_g"]].mean()
    for nom in (30.0, 40.0, 50.0):
        dv = m.loc[(nom, "High"), "measured_input_speed_hz"] - m.loc[(nom, "Low"), "measured_input_speed_hz"]
        assert 0.45 < dv < 0.56
        assert 1.7 < m.loc[(nom, "Low"), "rms_g"] / m.loc[(nom, "High"), "rms_g"] < 1.9
    tq = table.groupby("load_label")["inferred_relative_torque"]
    assert (tq.min()["Low"], tq.max()["Low"]) == (1.0, 1.0)
    assert 0.1 < tq.min()["High"] and tq.max()["High"] < 0.2
