"""The command line as users run it (in process): every command on every preset, `gms`,
`info`, `simulate --out/--plot`, `analyze` of its output, `demo --fast`, help text with
units, `--version`, and one-line errors with exit status 2."""
import json
from pathlib import Path

import numpy as np
import pytest

from gearjax.cli.app import main
from gearjax.presets import get_preset, gms_options_for
from gearjax.mesh.stiffness import gms_cycle

from gearjax.presets import preset_names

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
    assert out["gms_mean_N_per_m"] == pytest.approx(float(np.mean(k)), rel=1e-6)
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape == (256, 2) and data[:, 1].mean() == pytest.approx(out["gms_mean_N_per_m"], rel=1e-6)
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
    ["gms", "--slice-width-um", "20"], ["gms", "--stage", "1"], ["info", "--preset", "phm09_helical", "--stage", "2"],
    ["simulate", "--params", "fit.json", "--grade", "7"], ["simulate", "--load-label", "High"],
    ["simulate", "--grade", "0", "--source", "iso1328-2013"], ["simulate", "--source", "nonsense"],
    ["simulate", "--out", "/nonexistent/dir/s.npz"], ["demo", "--preset", "nope"],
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


@pytest.mark.parametrize("preset", preset_names())
def test_every_geometry_command_accepts_every_preset(preset, capsys):
    for cmd in (["info"], ["gms", "--n-points", "64"], ["errors", "--n-per-mesh", "8"]):
        assert main(cmd + ["--preset", preset, "--json"]) == 0, cmd
        assert _json(capsys)["preset"] == preset


@pytest.mark.parametrize("preset", preset_names())
def test_simulate_accepts_every_preset(preset, capsys):
    assert main(["simulate", "--preset", preset, "--duration-s", "0.01", "--settle-s", "0.01", "--grade", "7",
                 "--json"]) == 0
    out = _json(capsys)
    assert out["preset"] == preset and all(v > 0 for v in out["rms_g"].values())


def test_simulate_geometry_overrides(capsys):
    args = ["simulate", "--preset", "bgu_spur_17_38", "--speed-rps", "45", "--load-nm", "15", "--duration-s", "0.02",
            "--settle-s", "0.02", "--json"]
    assert main(args) == 0
    base = _json(capsys)["rms_g"]["vertical"]
    assert main(args + ["--teeth-pinion", "18", "--teeth-gear", "35", "--face-width-mm", "30"]) == 0
    out = _json(capsys)
    assert out["geometry_overrides"] == {"teeth_pinion": 18, "teeth_gear": 35, "face_width_mm": 30.0}
    assert abs(out["rms_g"]["vertical"] / base - 1) > 0.05


def test_simulate_out_plot_then_analyze(tmp_path, capsys):
    npz, png, spec = tmp_path / "s.npz", tmp_path / "s.png", tmp_path / "a.png"
    assert main(["simulate", "--preset", "bgu_spur_17_38", "--duration-s", "0.05", "--grade", "7", "--draws", "2",
                 "--out", str(npz), "--plot", str(png), "--json"]) == 0
    sim = _json(capsys)
    with np.load(npz) as z:
        assert z["vertical"].shape == (2, 2500)
        assert float(np.mean(np.std(z["vertical"], axis=-1))) == pytest.approx(sim["rms_g"]["vertical"], rel=1e-6)
        assert json.loads(str(z["meta"]))["preset"] == "bgu_spur_17_38"
    assert png.stat().st_size > 1000
    assert main(["analyze", str(npz), "--plot", str(spec), "--json"]) == 0
    out = _json(capsys)
    assert out["kind"] == "simulated" and out["speed_rps"] == 40.0
    assert out["channels"]["vertical"]["rms_g"] == pytest.approx(sim["rms_per_draw_g"]["vertical"][0], rel=1e-3)
    assert spec.stat().st_size > 1000
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]     # no temporaries left


def test_demo_fast(tmp_path, capsys):
    assert main(["demo", "--fast", "--out", str(tmp_path / "out"), "--json"]) == 0
    out = _json(capsys)
    files = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert files == ["khk_gms.png", "khk_signal_din7.npz", "khk_signal_din7.png", "khk_signal_ideal.npz",
                     "khk_signal_ideal.png", "khk_summary.json"]
    cases = out["simulation"]["cases"]
    assert cases["din7"]["rms_g"]["vertical"] > cases["ideal"]["rms_g"]["vertical"] > 0
    assert json.loads((tmp_path / "out" / "khk_summary.json").read_text())["preset"] == "khk"


def test_help_shows_units_and_version(capsys):
    assert main(["simulate", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for unit in ("[rps]", "[s]", "[N m]", "[Hz]", "[mm]", "[deg]", "[um]"):
        assert unit in text, unit
    from gearjax import __version__

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"gearjax {__version__}"
