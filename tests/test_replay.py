"""Profile-deviation excitation against the group's spur model (issue 13).

Replays of the reference's own deviation matrices (tests/data/bgu-spur, README there):
the error mesh force equals the reference's 4th signal column, and the vibration RMS
agrees, on the 0.25 s short copies, through `gearjax.reference.bgu` (the same numbers
`python -m gearjax.reference bgu --short` prints). Then gearjax's own DIN7 draws, with the reference's conventions, lie
in the distribution of the reference's seeds (full-record RMS, so full 0.95 s records).
Measured numbers and the causes: docs/excitation.md.
"""
import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gearjax.mesh.deviations import (DeviationConventions, ProfileErrorSpec,
                                     deviations_from_errors, draw_profile_errors, load_deviations, save_deviations,
                                     tooth_deviations)
from gearjax.mesh.excitation import deviation_excitation
from gearjax.presets import deviation_conventions_for, get_preset, gms_options_for, profile_errors_for
from gearjax.reference import bgu as compare_bgu

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "tests" / "data" / "bgu-spur"

SPUR = get_preset("bgu_spur_17_38")
OPTS = gms_options_for("bgu_spur_17_38")
REF_CONV = deviation_conventions_for("bgu_spur_17_38")
REPLAYS = compare_bgu.REPLAYS


@pytest.fixture(scope="module")
def cmp():
    return compare_bgu.Comparison(REF, short=True, draws=8)


@pytest.fixture(scope="module")
def replays(cmp):
    return {case: cmp.replay(case) for case in REPLAYS}


def test_preset_uses_the_reference_conventions():
    assert REF_CONV == DeviationConventions.reference()
    assert REF_CONV == DeviationConventions(grid="radius", interpolation="spline", excitation_phase="nominal")
    # every other preset keeps the physical default
    for name in ("khk", "ross_62_62", "phm09_helical"):
        assert deviation_conventions_for(name) == DeviationConventions()
    assert profile_errors_for("bgu_spur_17_38", grade=7).conventions == REF_CONV


@pytest.mark.parametrize("case", REPLAYS)
def test_replay_error_force_equals_the_reference(replays, case):
    """The error mesh force at the reference's sample times equals its 4th column: RMS of
    the difference <= 0.5 % of the force's RMS (mean removed; the issue's bound is 2 %).
    Measured: 0.12 % (slope), 0.12 % (form), 0.08 % (DIN7 seed 11); what is left is
    gearjax's own single-pair stiffness (0.06 % RMS from the reference's keq) and the
    table interpolation."""
    assert replays[case]["force_rel_rms_diff"] <= 0.005


def test_replay_force_discriminates_the_conventions(cmp, ref_dir):
    """The force comparison is sharp: the gear's matrix taken unflipped, or the rows
    placed at their contact radius on the physical path, or linear interpolation of the
    DIN7 draw's rows, each leave a difference well above the 2 % bound (or, for the
    interpolation, above the replay's own)."""
    case = "s17_38_din7_seed11"
    sig = compare_bgu.read_signal(ref_dir, case, short=True)
    dev = cmp.replay_deviations(case)
    tau = jnp.asarray(np.arange(sig.shape[0]) / 380.0)
    ref = sig[:, 3]

    def diff(d, opts=OPTS, conv=REF_CONV):
        f = np.asarray(deviation_excitation(SPUR, d, opts, conv).force(tau))
        return float(np.sqrt(np.mean((f - ref) ** 2)) / np.std(ref))

    unflipped = dataclasses.replace(dev, gear=dev.gear[::-1])
    assert diff(unflipped) > 0.3
    radius = dataclasses.replace(dev, coordinate="radius", gear=dev.gear[::-1])     # same rows, own direction
    assert diff(radius) < 0.02                                                        # = reference rows on its path
    assert diff(radius, opts=gms_options_for("bgu_spur_17_38", path="line_of_action")) > 0.05
    lin = diff(dev, conv=dataclasses.replace(REF_CONV, interpolation="linear"))
    assert lin > 5 * diff(dev)


@pytest.mark.parametrize("case", REPLAYS)
def test_replay_vibration_rms_within_3_percent(replays, case):
    """Vertical and horizontal RMS over the same 0.25 s as the short copy, within 3 %.
    Measured: slope -1.25 %, form -0.92 %, DIN7 seed 11 -2.8 % (ideal -1.75 %: gearjax's
    9.1 kHz resonance band is 6 % lower than the reference's, deterministic physics)."""
    e = replays[case]
    assert abs(e["rms_vrt_rel_err"]) <= 0.03
    assert abs(e["rms_hrz_rel_err"]) <= 0.03


def test_replay_with_mesh_phase_is_far_off(cmp):
    """The lookup phase is the main cause: the same slope matrices with the error force
    looked up by the mesh phase of the stiffness (the physical convention) give +18.6 %
    instead of -1.25 % (the offset is the input shaft's static twist, 0.025 mesh periods)."""
    c = compare_bgu.Comparison(cmp.ref_dir, short=True)
    c.conventions = dataclasses.replace(REF_CONV, excitation_phase="mesh")
    c._sims = cmp._sims
    e = c.replay("s17_38_slope9um")
    assert e["rms_vrt_rel_err"] > 0.10


def test_ideal_unchanged_and_zero_deviations_are_ideal(cmp):
    """Zero deviations (explicit, any conventions) give the ideal signal (to rounding), and the
    ideal RMS is the one documented against the reference (-1.75 %)."""
    sim = cmp.simulator(compare_bgu.SHORT_S)
    y0 = np.asarray(sim.run(40.0, 10.0))
    z = tooth_deviations(np.zeros((100, 17)), np.zeros((100, 38)), "reference")
    y1 = np.asarray(sim.run(40.0, 10.0, (deviation_excitation(SPUR, z, OPTS, REF_CONV),)))
    np.testing.assert_allclose(y1, y0, rtol=1e-6, atol=1e-6 * np.max(np.abs(y0)))
    e = cmp.ideal()
    assert -0.025 < e["rms_vrt_rel_err"] < -0.01 and -0.025 < e["rms_hrz_rel_err"] < -0.01
    assert abs(e["gms_max_rel_err"]) < 0.01


@pytest.fixture(scope="module")
def din7(cmp):
    return cmp.din7_seeds()


def test_din7_draws_in_the_reference_distribution(din7, ref_dir):
    """With the reference's conventions, gearjax's DIN7 mean over 8 draws (full 0.95 s
    records, seed 0) lies inside the reference's seed range 204.5-237.7 g and within 5 %
    of its mean 216.3 g; the coefficient of variation within a factor 2 of the reference's
    (5.8 %, sample std). Measured: 213.9 g, CV 4.2 %."""
    seeds = np.loadtxt(ref_dir / "s17_38_din7_seeds.csv", delimiter=",", skiprows=1)[:, 1]
    assert din7["draws"] >= 8
    m = din7["mean_vrt_g"]
    assert seeds.min() <= m <= seeds.max()
    assert abs(m / seeds.mean() - 1.0) <= 0.05
    assert 0.5 <= din7["cv_ratio"] <= 2.0


def test_din7_physical_conventions_are_lower(cmp, din7):
    """The physical conventions (error force at the stiffness' phase, roll grid, linear)
    give a DIN7 level about 10 % lower than the reference's conventions (measured 193.5 g
    against 213.9 g over the same 10 draws), mostly the lookup phase: the physical draws
    fall below the reference's lowest seed."""
    v = cmp.din7_draws(draws=4, conventions=DeviationConventions())[:, 0]
    ratio = np.mean(v) / np.mean(din7["rms_vrt_g"][:4])      # the same four draws
    assert 0.85 < ratio < 0.95
    assert np.mean(v) < 204.485


def test_draws_with_reference_conventions_are_reference_matrices():
    """A draw under the reference's conventions is Eq. 14 sampled at the rows (uniform in
    radius, s the roll fraction, gear flipped), and its excitation equals the replay of
    that matrix: the random draws and the replays share one path."""
    spec = profile_errors_for("bgu_spur_17_38", grade=7)
    err = draw_profile_errors(jax.random.key(5), SPUR, spec)
    dev = deviations_from_errors(err, SPUR, "reference")
    p = SPUR.to_runtime()
    # row 0 of the pinion: its ICP (ds 0): f_f/2 sin(phi) + random_0
    t = 3
    w = err.pinion
    np.testing.assert_allclose(float(dev.pinion[0, t]),
                               0.5 * float(w.f_f[t]) * np.sin(float(w.phase[t])) + float(w.random[t, 0]), rtol=1e-6)
    # last row of the gear matrix is its ICP; first row its tip (ds 1)
    g = err.gear
    tip = float(g.f_Ha[t]) + 0.5 * float(g.f_f[t]) * np.sin(2 * np.pi * float(g.n[t]) + float(g.phase[t]))
    np.testing.assert_allclose(float(dev.gear[0, t]), tip + float(g.random[t, -1]), rtol=1e-6)
    from gearjax.mesh.excitation import draw_excitations

    a = draw_excitations(jax.random.key(5)[None], SPUR, spec, OPTS)
    b = deviation_excitation(SPUR, dev, OPTS, REF_CONV)
    np.testing.assert_allclose(np.asarray(a.P[0]), np.asarray(b.P), rtol=1e-6, atol=1e-9)
    assert a.lookup == b.lookup == "nominal"
    assert p.z_p == 17


def test_compare_script_json(cmp, replays, din7, capsys):
    """The script's JSON holds every case with the five signed errors (null where not
    applicable); on the short copies it reproduces the numbers the tests assert."""
    res = {"cases": {**replays, "s17_38_din7_seeds": din7}}
    out = compare_bgu.table({**res, "not_expressible": list(compare_bgu.NOT_EXPRESSIBLE)})
    assert "s17_38_slope9um" in out and "DIN7 mean" in out
    for e in res["cases"].values():
        assert set(compare_bgu.KEYS) <= set(e)
    assert din7["force_rel_rms_diff"] is None and din7["kurtosis_rel_err"] is None
    rc = compare_bgu.main(["--json", "--short", "--case", "s17_38_form11um", "--ref-dir", str(cmp.ref_dir)])
    assert rc == 0
    got = json.loads(capsys.readouterr().out)["cases"]["s17_38_form11um"]
    for k in compare_bgu.KEYS:
        assert got[k] == pytest.approx(replays["s17_38_form11um"][k], rel=1e-6)
    assert compare_bgu.main(["--case", "s17_38_no_such_case", "--short"]) == 2
    assert compare_bgu.main(["--draws", "0"]) == 2


def test_load_save_roundtrip(tmp_path, ref_dir):
    dev = load_deviations(ref_dir / "s17_38_din7_seed11_errs_in_um.csv", geometry=SPUR)
    assert dev.coordinate == "reference" and dev.pinion.shape == (100, 17) and dev.gear.shape == (100, 38)
    raw = np.loadtxt(ref_dir / "s17_38_din7_seed11_errs_out_um.csv", delimiter=",")
    np.testing.assert_allclose(np.asarray(dev.gear), raw * 1e-6, rtol=1e-6)
    path = save_deviations(tmp_path / "d.npz", dev)
    back = load_deviations(path)
    assert back.coordinate == "reference"
    np.testing.assert_allclose(np.asarray(back.pinion), np.asarray(dev.pinion), rtol=1e-6)
    # two generic CSVs with their coordinate
    again = load_deviations(ref_dir / "s17_38_slope9um_errs_in_um.csv",
                            gear=ref_dir / "s17_38_slope9um_errs_out_um.csv", coordinate="reference")
    assert float(again.gear[0, 0]) == pytest.approx(9e-6)


@pytest.mark.parametrize("kw, match", [
    (dict(pinion=np.zeros((100, 17)), gear=np.zeros((99, 38))), "points along the profile"),
    (dict(pinion=np.zeros((100, 17)), gear=np.zeros((100, 38)), coordinate="arc"), "coordinate"),
    (dict(pinion=np.zeros((100, 17)), gear=np.zeros((100, 38)), unit="mm"), "unit"),
    (dict(pinion=np.full((100, 17), 5.0), gear=np.zeros((100, 38))), "pinion.*valid range"),
    (dict(pinion=np.full((100, 17), np.nan), gear=np.zeros((100, 38))), "pinion has non-finite"),
    (dict(pinion=np.zeros(17), gear=np.zeros((100, 38))), "pinion must have"),
    (dict(pinion=np.zeros((100, 17)), gear=np.zeros((100, 38)), f_Hbeta_gear=np.zeros(37)), "f_Hbeta_gear"),
    (dict(pinion=np.zeros((100, 17)), gear=np.zeros((100, 37)), geometry=SPUR), "teeth"),
])
def test_bad_deviations(kw, match):
    with pytest.raises(ValueError, match=match):
        tooth_deviations(**kw)


def test_bad_files(tmp_path, ref_dir):
    with pytest.raises(ValueError, match="does not exist"):
        load_deviations(tmp_path / "none.npz")
    with pytest.raises(ValueError, match="give gear="):
        load_deviations(ref_dir / "s17_38_din7_seeds.csv")
    np.savez(tmp_path / "bad.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="pinion and gear"):
        load_deviations(tmp_path / "bad.npz")
    np.savez(tmp_path / "nocoord.npz", pinion=np.zeros((10, 17)), gear=np.zeros((10, 38)))
    with pytest.raises(ValueError, match="coordinate"):
        load_deviations(tmp_path / "nocoord.npz")
    with pytest.raises(ValueError, match="teeth"):
        deviation_excitation(get_preset("khk"), load_deviations(ref_dir / "s17_38_slope9um_errs_in_um.csv"))
    with pytest.raises(ValueError, match="an .npz or a .csv"):
        load_deviations(tmp_path / "x.txt")


def test_train_excitations_for_the_simulator(cmp, ref_dir):
    """`train_excitations` gives `Simulator.simulate` the explicit deviations (the CLI's
    --deviations path): the same signal as running the replay's excitation directly."""
    from gearjax.mesh.excitation import train_excitations
    from gearjax.presets import get_train

    sim = cmp.simulator(compare_bgu.SHORT_S)
    dev = load_deviations(ref_dir / "s17_38_form11um_errs_in_um.csv").starting_at(170)
    ex = train_excitations(get_train("bgu_spur_17_38"), dev, REF_CONV)
    assert len(ex) == 1 and ex[0].P.shape == (1, 17, 793) and ex[0].lookup == "nominal"
    r = sim.simulate(40.0, 10.0, draws=1, excitations=ex)
    y = np.asarray(sim.run(40.0, 10.0, (deviation_excitation(SPUR, dev, OPTS, REF_CONV),)))
    np.testing.assert_allclose(r.channels["vertical"][0], y[0], rtol=1e-6, atol=1e-6 * np.max(np.abs(y[0])))
    with pytest.raises(ValueError, match="stage"):
        train_excitations(get_train("bgu_spur_17_38"), dev, REF_CONV, stage=1)
