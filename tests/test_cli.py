"""CLI of the foundation and analysis layers: `gms`, `info`, `analyze` (JSON output,
files written, one-line errors with exit status 2)."""
import json
from pathlib import Path

import numpy as np
import pytest

from gearjax.cli.app import main
from gearjax.presets import get_preset, gms_options_for
from gearjax.mesh.stiffness import gms_cycle

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
RUN = SHARED / "data" / "phm09-helical1" / "helical 1_30hz_High_1.zip"


def _json(capsys):
    return json.loads(capsys.readouterr().out)


def test_gms_json_csv_and_plot(tmp_path, capsys):
    csv, png = tmp_path / "g.csv", tmp_path / "g.png"
    assert main(["gms", "--preset", "bgu_spur_17_38", "--n-points", "256", "--out", str(csv),
                 "--plot", str(png), "--json"]) == 0
    out = _json(capsys)
    _, k = gms_cycle(get_preset("bgu_spur_17_38"), gms_options_for("bgu_spur_17_38"), 256)
    assert out["gms_mean_N_per_m"] == pytest.approx(float(np.mean(k)), rel=1e-12)
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape == (256, 2) and data[:, 1].mean() == pytest.approx(out["gms_mean_N_per_m"], rel=1e-8)
    assert png.stat().st_size > 1000
    assert not list(tmp_path.glob("*.tmp*"))


def test_gms_overrides_change_the_result(capsys):
    assert main(["gms", "--preset", "khk", "--face-width-mm", "10", "--json"]) == 0
    narrow = _json(capsys)["gms_mean_N_per_m"]
    assert main(["gms", "--preset", "khk", "--json"]) == 0
    wide = _json(capsys)["gms_mean_N_per_m"]
    assert 1.8 < wide / narrow < 2.2          # stiffness ~ proportional to face width


def test_info_json(capsys):
    assert main(["info", "--preset", "khk", "--json"]) == 0
    out = _json(capsys)
    assert 2.60 <= out["geometry"]["total_contact_ratio"] <= 2.70
    assert len(out["natural_frequencies_hz"]) == 13 and out["natural_frequencies_hz"][0] > 0


@pytest.mark.parametrize("args", [
    ["gms", "--helix-angle-deg", "50"], ["gms", "--teeth-pinion", "4"], ["gms", "--module-mm", "-1"],
    ["gms", "--face-width-mm", "0"], ["gms", "--mode", "paper", "--slice-width-um", "0"],
    ["gms", "--mode", "exact"], ["gms", "--preset", "nope"], ["gms", "--out", "/nonexistent/dir/g.csv"],
    ["info", "--pressure-angle-deg", "nan"], ["info", "--teeth-gear", "abc"], ["gms", "--bogus", "1"],
])
def test_bad_input_one_line_exit_2(args, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")


def test_analyze_phm09_run(capsys, tmp_path):
    if not RUN.is_file():
        pytest.skip("../shared PHM09 data absent")
    png = tmp_path / "s.png"
    assert main(["analyze", str(RUN), "--plot", str(png), "--json"]) == 0
    out = _json(capsys)
    assert out["channels"]["input"]["rms_g"] == pytest.approx(0.338552, rel=1e-3)
    assert out["measured_input_speed_hz"] == pytest.approx(29.93, abs=0.05)
    assert png.stat().st_size > 1000


def test_analyze_bad_input(tmp_path, capsys):
    assert main(["analyze", str(tmp_path / "missing.zip")]) == 2
    bad = tmp_path / "x.dat"
    bad.write_text("1 2 3\n")
    assert main(["analyze", str(bad)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 2
