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
    # module-scoped twin of conftest's phm09_dir (a function-scoped fixture cannot feed the
    # module fixtures below): skips without ../shared; under CI=true conftest fails the run
    if not DATA.is_dir() or not any(DATA.glob("*.zip")):
        pytest.skip(f"PHM09 data not available under {DATA}")
    return DATA


# One raw record per speed and load label (repeat 1 of each), each loaded once (~0.8 s a
# record: unzip + parse 266 656 rows + tach edges) and summarised by the loader's own code.
RUNS1 = tuple(f"helical 1_{s}hz_{lab}_1" for s in (30, 40, 50) for lab in ("High", "Low"))


@pytest.fixture(scope="module")
def runs1(data_dir):
    return {r: load_run(data_dir / f"{r}.zip") for r in RUNS1}


@pytest.fixture(scope="module")
def derived(runs1):
    """The table's rows of the six repeat-1 records, computed now from the raw records
    (`phm09.summarise_run`, what tests/tools/make_phm09_table.py writes)."""
    return pd.DataFrame([row for ds in runs1.values() for row in phm09.summarise_run(ds)])


@pytest.fixture(scope="module")
def run30(runs1):
    return runs1[RUN]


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


def test_stored_table_is_fresh(derived, table):
    """gearjax/data/phm09_measured.csv is what `tests/tools/make_phm09_table.py` computes now
    from the raw records (a freshness check of the shipped table against the loader and
    summary code), for one record per speed and load label (repeat 1): every stored value of
    those 12 rows (speed, RMS, 18 order amplitudes per channel) to 1e-6 relative. The table
    stores 9 significant digits (`%.9g`: rounding <= 5e-9); achieved <= 4.1e-9 (amp_o8 of
    50 Hz Low); 1e-6 is the floor for round-off across CPUs (250x the achieved)."""
    assert set(derived["run"]) == set(RUNS1) and len(derived) == 12
    for run in RUNS1:
        want = derived[derived["run"] == run].reset_index(drop=True)
        got = table[table["run"] == run].reset_index(drop=True)
        assert list(got["channel"]) == ["input", "output"], run
        for col in want.columns:
            if want[col].dtype.kind == "f":
                np.testing.assert_allclose(got[col], want[col], rtol=1e-6, err_msg=f"{run} {col}")
            else:
                assert list(got[col]) == list(want[col]), (run, col)
    got = table.set_index(["run", "channel"])
    assert got.loc[(RUN, "input"), "rms_g"] == pytest.approx(0.338552, rel=1e-3)
    # the relative torque from the speeds: the repeat-1 speeds derived now, the repeat-2 ones
    # stored (the level's mean slip takes both); speeds are stored to 9 digits and slip
    # (~0.07 Hz) amplifies their rounding ~500x, hence 1e-5 (achieved 2.1e-7)
    mixed = table.copy()
    speed1 = derived.set_index(["run", "channel"])["measured_input_speed_hz"]
    rep1 = mixed["repeat"] == 1
    mixed.loc[rep1, "measured_input_speed_hz"] = [speed1[(r, c)] for r, c in zip(mixed.loc[rep1, "run"],
                                                                                   mixed.loc[rep1, "channel"])]
    np.testing.assert_allclose(phm09.infer_relative_torque(mixed), table["inferred_relative_torque"], rtol=1e-5)


def _make_table_script():
    import importlib.util

    path = Path(__file__).resolve().parent / "tools" / "make_phm09_table.py"
    spec = importlib.util.spec_from_file_location("make_phm09_table", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_table_covers_every_record_with_the_scripts_layout(data_dir, derived, table):
    """One pair of rows (input, output) per raw record in ../shared (12 zips), the run's
    speed, label and repeat those its file name gives (`parse_name`); the columns those
    `summarise_run` makes now plus inferred_relative_torque; the '#' header what the
    script's `provenance` writes for this table now (less its date line)."""
    stems = sorted(f.stem for f in data_dir.glob("*.zip"))
    assert len(stems) == 12 and sorted(set(table["run"])) == stems
    for run, g in table.groupby("run"):
        assert list(g["channel"]) == ["input", "output"], run
        info = phm09.parse_name(f"{run}.zip")
        for k in ("nominal_speed_hz", "load_label", "repeat"):
            assert set(g[k]) == {info[k]}, (run, k)
    assert list(table.columns) == list(derived.columns) + ["inferred_relative_torque"]
    head = [ln for ln in CSV.read_text().splitlines() if ln.startswith("#")]
    want = _make_table_script().provenance(table)
    keep = lambda lines: [ln for ln in lines if not ln.startswith("# generated:")]  # noqa: E731
    assert keep(head) == keep(want)
    assert any(ln.startswith("# generated:") and "make_phm09_table.py" in ln for ln in head)


def test_repeat_to_repeat_rms_within_5_percent(derived, table):
    """The two repeats of a speed and label agree in RMS within 5 % on both channels: the
    repeat-1 RMS computed now from the raw record against the stored repeat 2 (its row is
    made by the same code; the freshness of repeat 1 is checked above). Measured: 0.2-3.8 %
    (the largest: 40 Hz Low input, 0.7775 / 0.8079 g)."""
    stored2 = table[table["repeat"] == 2].set_index(["nominal_speed_hz", "load_label", "channel"])["rms_g"]
    assert len(stored2) == 12
    for _, r in derived.iterrows():
        key = (r["nominal_speed_hz"], r["load_label"], r["channel"])
        assert abs(r["rms_g"] / stored2[key] - 1) < 0.05, (key, r["rms_g"], stored2[key])


def test_low_label_runs_slower_and_louder(derived):
    """The finding written in the CSV's header, from the raw records (repeat 1): at each
    speed the 'Low' run turns 0.50-0.51 Hz slower (more induction-motor slip) and has
    1.75-1.80x the input RMS of the 'High' run, so 'Low' is the heavier load; the relative
    torque from the slip (`infer_relative_torque`) is 1 for 'Low' and 0.12-0.17 for 'High'."""
    inp = derived[derived["channel"] == "input"].set_index(["nominal_speed_hz", "load_label"])
    for nom in (30.0, 40.0, 50.0):
        dv = inp.loc[(nom, "High"), "measured_input_speed_hz"] - inp.loc[(nom, "Low"), "measured_input_speed_hz"]
        assert 0.45 < dv < 0.56, (nom, dv)
        assert 1.7 < inp.loc[(nom, "Low"), "rms_g"] / inp.loc[(nom, "High"), "rms_g"] < 1.9, nom
    tq = phm09.infer_relative_torque(derived).groupby(derived["load_label"])
    assert (tq.min()["Low"], tq.max()["Low"]) == (1.0, 1.0)
    assert 0.1 < tq.min()["High"] and tq.max()["High"] < 0.2
