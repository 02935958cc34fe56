"""The command line as users run it (in process): every command on every preset, `gms`,
`info`, `simulate --out/--plot`, `analyze` of its output, `demo --fast`, help text with
units, `--version`, and one-line errors with exit status 2."""
import io
import json
import zipfile
from pathlib import Path

import equinox as eqx
import jax
import numpy as np
import pytest

from gearjax.cli.app import main
from gearjax.dynamics.assembly import assemble, natural_frequencies
from gearjax.dynamics.simulate import Simulator
from gearjax.mesh.deviations import ProfileErrorSpec, draw_profile_errors
from gearjax.mesh.excitation import force_over_hunting_period, mesh_excitation
from gearjax.mesh.gms import gms_cycle
from gearjax.presets import deviation_conventions_for, get_preset, get_train, gms_options_for, preset_names

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
RUN = SHARED / "data" / "phm09-helical1" / "helical 1_30hz_High_1.zip"


def _json(capsys):
    return json.loads(capsys.readouterr().out)


# The CLI prints what the API computes for the same inputs: the same program in the same
# process, so the printed numbers are the API's to round-off of the JSON (none: Python's
# float repr round-trips); asserted to 1e-9 relative.
REL = 1e-9


def _same_rms(printed: dict, api: dict):
    assert set(printed) == set(api)
    for ch, v in api.items():
        assert printed[ch] == pytest.approx(v, rel=REL), ch


def _sim_api(preset, duration_s, settle_s=None, speed=40.0, load=10.0, grade=0, draws=1, **geometry):
    """`simulate`'s documented defaults (50 kHz, 40 rps, 10 N m, bgu tolerances, seed 0, the
    preset's channels) through the API; the same Simulator arguments as the command, so the
    same compiled program."""
    sim = Simulator(get_train(preset, **geometry), fs_hz=50_000.0, duration_s=duration_s, settle_s=settle_s)
    return sim.simulate(speed, load, spec=ProfileErrorSpec(grade=grade, source="bgu"), seed=0, draws=draws)


def _gms_api(cfg, preset, n):
    _, k = gms_cycle(cfg, gms_options_for(preset), n)
    k = np.asarray(k)
    return {"gms_min_N_per_m": float(k.min()), "gms_max_N_per_m": float(k.max()), "gms_mean_N_per_m": float(k.mean())}


def _errors_api(preset, n_per_mesh, grade=7, seed=0):
    """`errors`' draw: jax.random.key(seed), the preset's deviation conventions and GMS
    options, the excitation force over the hunting period at n_per_mesh points."""
    cfg = get_preset(preset)
    conv = deviation_conventions_for(preset)
    spec = ProfileErrorSpec(grade=grade, source="bgu", conventions=conv)
    err = draw_profile_errors(jax.random.key(seed), cfg, spec)
    exc = mesh_excitation(cfg, err, gms_options_for(preset), conventions=conv)
    f = np.asarray(force_over_hunting_period(exc, n_per_mesh)[1])
    return {"hunting_period_meshes": exc.hunting_period, "excitation_rms_N": float(np.sqrt(np.mean(f**2))),
            "excitation_peak_N": float(np.max(np.abs(f))),
            "mean_f_Ha_um": {"pinion": float(np.mean(err.pinion.f_Ha)) * 1e6,
                             "gear": float(np.mean(err.gear.f_Ha)) * 1e6}}


def test_gms_json_csv_and_plot(tmp_path, capsys):
    csv, png = tmp_path / "g.csv", tmp_path / "g.png"
    assert main(["gms", "--preset", "bgu_spur_17_38", "--n-points", "256", "--out", str(csv),
                 "--plot", str(png), "--json"]) == 0
    out = _json(capsys)
    tau, k = (np.asarray(a) for a in gms_cycle(get_preset("bgu_spur_17_38"), gms_options_for("bgu_spur_17_38"), 256))
    for key, v in (("gms_min_N_per_m", k.min()), ("gms_max_N_per_m", k.max()), ("gms_mean_N_per_m", k.mean())):
        assert out[key] == pytest.approx(float(v), rel=REL), key
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    # the CSV holds the curve itself (to the digits the file keeps: 1e-6 relative asserted)
    assert data.shape == (256, 2)
    np.testing.assert_allclose(data[:, 0], tau, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(data[:, 1], k, rtol=1e-6)
    assert png.stat().st_size > 1000
    assert not list(tmp_path.glob("*.tmp*"))


def test_gms_overrides_change_the_result(capsys):
    assert main(["gms", "--preset", "khk", "--face-width-mm", "10", "--json"]) == 0
    narrow = _json(capsys)["gms_mean_N_per_m"]
    assert main(["gms", "--preset", "khk", "--json"]) == 0
    wide = _json(capsys)["gms_mean_N_per_m"]
    assert 1.8 < wide / narrow < 2.2          # stiffness ~ proportional to face width
    assert narrow == pytest.approx(_gms_api(get_preset("khk", face_width_mm=10.0), "khk", 512)["gms_mean_N_per_m"],
                                   rel=REL)
    assert wide == pytest.approx(_gms_api(get_preset("khk"), "khk", 512)["gms_mean_N_per_m"], rel=REL)


def test_info_json(capsys):
    assert main(["info", "--preset", "khk", "--json"]) == 0
    out = _json(capsys)
    assert 2.60 <= out["geometry"]["total_contact_ratio"] <= 2.70
    s = assemble(get_train("khk"))
    f, _ = natural_frequencies(s.mass, s.K_mean())
    np.testing.assert_allclose(out["natural_frequencies_hz"], np.asarray(f), rtol=REL)
    assert len(out["natural_frequencies_hz"]) == 13 and out["natural_frequencies_hz"][0] > 0


def test_analyze_phm09_run(capsys, tmp_path):
    if not RUN.is_file():
        pytest.skip("../shared PHM09 data absent")
    png = tmp_path / "s.png"
    assert main(["analyze", str(RUN), "--plot", str(png), "--json"]) == 0
    out = _json(capsys)
    # from the raw record, not through gearjax: columns input, output [V], tach [V] at
    # 66 666.7 Hz; the input accelerometer at 0.010 V/g; the tach 10 pulses per revolution
    with zipfile.ZipFile(RUN) as z:
        raw = np.loadtxt(io.BytesIO(z.read(z.namelist()[0])))
    assert out["channels"]["input"]["rms_g"] == pytest.approx(float(np.std(raw[:, 0] / 0.010)), rel=REL)
    tach, fs = raw[:, 2], 200_000.0 / 3.0
    level = 0.5 * (tach.min() + tach.max())
    up = np.nonzero((tach[:-1] < level) & (tach[1:] >= level))[0]       # rising edges, to a sample
    speed = (len(up) - 1) / ((up[-1] - up[0]) / fs) / 10
    # edges found to one sample (15 us) at each end of a 4.0 s span: 7.5e-6 relative at most
    # (achieved 3.4e-7 against gearjax's interpolated edges)
    assert out["measured_input_speed_hz"] == pytest.approx(speed, rel=1e-5)
    assert out["measured_input_speed_hz"] == pytest.approx(30.0, abs=0.1)      # the run's nominal 30 Hz
    from gearjax.data import phm09

    rows = {r["channel"]: r for r in phm09.summarise_run(phm09.load_run(RUN))}
    for ch, vals in out["channels"].items():
        for key, v in vals.items():
            assert v == pytest.approx(rows[ch][key], rel=REL), (ch, key)
    assert png.stat().st_size > 1000


@pytest.mark.parametrize("preset", preset_names())
def test_every_geometry_command_accepts_every_preset(preset, capsys):
    """info, gms, errors on every preset print the API's numbers for that preset."""
    cfg = get_preset(preset)
    assert main(["info", "--preset", preset, "--json"]) == 0
    out = _json(capsys)
    s = assemble(get_train(preset))
    f, _ = natural_frequencies(s.mass, s.K_mean())
    np.testing.assert_allclose(out["natural_frequencies_hz"], np.asarray(f), rtol=REL)
    summ = cfg.summary()
    for key in ("total_contact_ratio", "transverse_contact_ratio", "overlap_ratio", "center_distance_mm"):
        assert out["geometry"][key] == pytest.approx(summ[key], rel=REL), key
    assert main(["gms", "--preset", preset, "--n-points", "64", "--json"]) == 0
    out = _json(capsys)
    for key, v in _gms_api(cfg, preset, 64).items():
        assert out[key] == pytest.approx(v, rel=REL), key
    assert main(["errors", "--preset", preset, "--n-per-mesh", "8", "--json"]) == 0
    out = _json(capsys)
    api = _errors_api(preset, 8)
    assert out["hunting_period_meshes"] == api["hunting_period_meshes"]
    for key in ("excitation_rms_N", "excitation_peak_N"):
        assert out[key] == pytest.approx(api[key], rel=REL), key
    for w in ("pinion", "gear"):
        assert out["mean_f_Ha_um"][w] == pytest.approx(api["mean_f_Ha_um"][w], rel=REL), w
    assert out["excitation_rms_N"] > 0


@pytest.mark.parametrize("preset", preset_names())
def test_simulate_accepts_every_preset(preset, capsys):
    assert main(["simulate", "--preset", preset, "--duration-s", "0.01", "--settle-s", "0.01", "--grade", "7",
                 "--json"]) == 0
    out = _json(capsys)
    assert out["preset"] == preset and out["speed_rps"] == 40.0 and out["load_nm"] == 10.0
    _same_rms(out["rms_g"], _sim_api(preset, 0.01, 0.01, grade=7).rms())
    assert all(v > 0 for v in out["rms_g"].values())


def test_simulate_geometry_overrides(capsys):
    """The custom-geometry command line: an 18:35 pair, 30 mm wide, at 45 rps, 15 N m, gives
    the API's result for that geometry, and not the preset's (17:38, 20 mm)."""
    args = ["simulate", "--preset", "bgu_spur_17_38", "--speed-rps", "45", "--load-nm", "15", "--duration-s", "0.02",
            "--settle-s", "0.02", "--json"]
    assert main(args) == 0
    base = _json(capsys)["rms_g"]
    assert main(args + ["--teeth-pinion", "18", "--teeth-gear", "35", "--face-width-mm", "30"]) == 0
    out = _json(capsys)
    assert out["geometry_overrides"] == {"teeth_pinion": 18, "teeth_gear": 35, "face_width_mm": 30.0}
    assert out["speed_rps"] == 45.0 and out["load_nm"] == 15.0
    _same_rms(out["rms_g"], _sim_api("bgu_spur_17_38", 0.02, 0.02, speed=45.0, load=15.0, teeth_pinion=18,
                                     teeth_gear=35, face_width_mm=30.0).rms())
    _same_rms(base, _sim_api("bgu_spur_17_38", 0.02, 0.02, speed=45.0, load=15.0).rms())
    assert abs(out["rms_g"]["vertical"] / base["vertical"] - 1) > 0.05


def test_simulate_out_plot_then_analyze(tmp_path, capsys):
    npz, png, spec = tmp_path / "s.npz", tmp_path / "s.png", tmp_path / "a.png"
    assert main(["simulate", "--preset", "bgu_spur_17_38", "--duration-s", "0.05", "--grade", "7", "--draws", "2",
                 "--out", str(npz), "--plot", str(png), "--json"]) == 0
    sim = _json(capsys)
    api = _sim_api("bgu_spur_17_38", 0.05, grade=7, draws=2)
    for ch, v in api.rms_per_draw().items():
        np.testing.assert_allclose(sim["rms_per_draw_g"][ch], v, rtol=REL, err_msg=ch)
    with np.load(npz) as z:
        assert z["vertical"].shape == (2, 2500)
        np.testing.assert_allclose(z["vertical"], api.channels["vertical"], rtol=REL, atol=REL * np.abs(z["vertical"]).max())
        assert float(np.mean(np.std(z["vertical"], axis=-1))) == pytest.approx(sim["rms_g"]["vertical"], rel=1e-6)
        assert json.loads(str(z["meta"]))["preset"] == "bgu_spur_17_38"
    assert png.stat().st_size > 1000
    assert main(["analyze", str(npz), "--plot", str(spec), "--json"]) == 0
    out = _json(capsys)
    assert out["kind"] == "simulated" and out["speed_rps"] == 40.0
    assert out["channels"]["vertical"]["rms_g"] == pytest.approx(sim["rms_per_draw_g"]["vertical"][0], rel=1e-3)
    assert spec.stat().st_size > 1000
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]     # no temporaries left


def test_demo_fast(tmp_path, capsys, monkeypatch):
    import gearjax.cli.demo as demo_mod
    from gearjax import diagnostics as D
    from gearjax.mesh.faults import parse_fault
    from gearjax.plots.diagnostics import FAULT_COLOR
    from gearjax.plots.signals import MESH_COLOR

    figs = {}
    save = demo_mod.save_figure

    def keep(fig, path):                        # the demo's Figures, to check their panels
        figs[Path(path).name] = fig
        return save(fig, path)

    monkeypatch.setattr(demo_mod, "save_figure", keep)
    assert main(["demo", "--fast", "--out", str(tmp_path / "out"), "--json"]) == 0
    out = _json(capsys)
    files = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert files == ["khk_gms.png", "khk_order_spectra.png", "khk_signal_faulty.npz", "khk_signal_healthy.npz",
                     "khk_signals.png", "khk_summary.json", "khk_tsa.png"]
    assert json.loads((tmp_path / "out" / "khk_summary.json").read_text()) == out
    # the demo's documented job through the API: the GMS over one mesh cycle (512 points),
    # then DIN7 (grade 7, seed 0) at 40 rps, 10 N m, 50 kHz, 0.06 s kept, healthy and with
    # DEMO_FAULT; the gear's condition indicators of the vertical signal
    train = get_train("khk")
    st = train.stages[0]
    _, k = gms_cycle(st.geometry, st.gms, 512)
    k = np.asarray(k)
    for key, v in (("gms_min_N_per_m", k.min()), ("gms_max_N_per_m", k.max()), ("gms_mean_N_per_m", k.mean())):
        assert out[key] == pytest.approx(float(v), rel=REL), key
    fault = parse_fault(demo_mod.DEMO_FAULT, st.geometry)
    assert out["fault"]["tooth"] == fault.tooth == 10 and out["fault"]["wheel"] == "gear"
    sim_f = Simulator(train, fs_hz=50_000.0, duration_s=0.06, faults=[fault])
    assert out["simulation"]["settle_s"] == sim_f.settle_s
    # healthy: the faulty simulator's compiled program on the healthy system, whose GMS
    # table is the healthy one-cycle table repeated over the fault period (40 mesh cycles)
    # and every other array the plain healthy assembly's (the plain healthy Simulator gives
    # the same signal to 1e-8 of its peak, the table index's round-off: not compiled here)
    plain = assemble(train)
    healthy = demo_mod.healthy_system_like(train, sim_f.system)
    assert healthy.meshes[0].n_periods == sim_f.system.meshes[0].n_periods == 40
    np.testing.assert_array_equal(healthy.meshes[0].gms, np.tile(np.asarray(plain.meshes[0].gms), 40))
    la = jax.tree_util.tree_leaves(eqx.tree_at(lambda s: s.meshes[0].gms, healthy, plain.meshes[0].gms))
    lb = jax.tree_util.tree_leaves(plain)
    assert len(la) == len(lb) and all(np.array_equal(a, b) for a, b in zip(la, lb))
    sim_h = sim_f.with_system(healthy)
    np.testing.assert_allclose(out["simulation"]["natural_frequencies_hz"], sim_h.natural_frequencies_hz, rtol=REL)
    f_plain, _ = natural_frequencies(plain.mass, plain.K_mean())
    np.testing.assert_allclose(sim_h.natural_frequencies_hz, np.asarray(f_plain), rtol=1e-9)
    cases = out["simulation"]["cases"]
    for label, sim in (("healthy", sim_h), ("faulty", sim_f)):
        r = sim.simulate(40.0, 10.0, spec=ProfileErrorSpec(grade=7), seed=0, draws=1)
        x = r.channels["vertical"][0]
        with np.load(tmp_path / "out" / f"khk_signal_{label}.npz") as z:
            np.testing.assert_allclose(z["vertical"], x, rtol=REL, atol=REL * np.abs(x).max())
        _same_rms(cases[label]["rms_g"], r.rms())
        ind = D.condition_indicators(x, 50_000.0, 40, speed_rps=40.0, shaft_ratio=0.5)
        for name, v in ind.items():
            assert cases[label]["indicators"]["gear"][name] == pytest.approx(v, rel=REL), (label, name)
    # the spall on the gear raises the difference signal's kurtosis (FM4) and FM0
    hi, fi = cases["healthy"]["indicators"]["gear"], cases["faulty"]["indicators"]["gear"]
    assert fi["fm4"] > hi["fm4"] + 1.0 and fi["fm0"] > hi["fm0"]
    # the figures: GMS (whole revolution and zoom), signals + PSD, order spectra in gear
    # orders (mesh harmonics at 40, 80, 120), TSA / difference with tooth 10 at 90 deg
    assert sorted(figs) == ["khk_gms.png", "khk_order_spectra.png", "khk_signals.png", "khk_tsa.png"]
    assert len(figs["khk_gms.png"].axes) == 2 and len(figs["khk_signals.png"].axes) == 3
    spectra = figs["khk_order_spectra.png"].axes
    assert len(spectra) == 2
    for ax in spectra:
        marks = sorted(float(ln.get_xdata()[0]) for ln in ax.get_lines()
                       if ln.get_color() == MESH_COLOR and len(ln.get_xdata()) == 2)
        assert marks == [40.0, 80.0, 120.0]
        assert "gear-shaft order" in ax.get_xlabel()
    tsa = figs["khk_tsa.png"].axes
    assert len(tsa) == 4
    for ax in tsa:
        assert [float(ln.get_xdata()[0]) for ln in ax.get_lines() if ln.get_color() == FAULT_COLOR] == [90.0]
    # the faulty difference signal's largest excursion lies in tooth 10's passage through the
    # mesh (90 deg to 90 + 360 x 2.65 / 40 deg)
    eps = out["geometry"]["total_contact_ratio"]
    ln = [c for c in tsa[3].get_lines() if len(c.get_xdata()) > 2][0]
    a, d = np.asarray(ln.get_xdata()), np.asarray(ln.get_ydata())
    assert 90.0 <= a[np.argmax(np.abs(d))] <= 90.0 + 360.0 * eps / 40


def test_help_shows_units_and_version(capsys):
    assert main(["simulate", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for unit in ("[rps]", "[s]", "[N m]", "[Hz]", "[mm]", "[deg]", "[um]"):
        assert unit in text, unit
    from gearjax import __version__

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"gearjax {__version__}"
