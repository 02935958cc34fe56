"""Shaft-order modulation (issue 16 items 1-2): eccentricity against the group's model,
pitch deviations (ISO 1328-1:2013) and their sidebands.

Sideband amplitudes of 0.25 s records are least-squares fits of the tones
h f_mesh + a f_in + b f_out (|a|, |b| <= 2) around a mesh harmonic, Hann-weighted (the
record holds 10 input and 4.5 output revolutions, too short for bins of the output
shaft's orders). The reference's values are from its whole hunting cycle
(tests/data/bgu-spur/<case>_orders.csv, tests/tools/make_test_data_modulation.py), where every
such tone is on a bin; the estimator reproduces them from the reference's own 0.25 s
copy (checked below), so the comparison tests the model, not the estimator.
"""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gearjax.dynamics.simulate import Simulator
from gearjax.dynamics.modulated import eccentricity_excitation, modulated_excitations
from gearjax.mesh.modulation import (Eccentricity, EccentricityForce, PitchErrorSpec, SumExcitation,
                                     combine_excitations, draw_pitch_deviations, eccentricity_displacement,
                                     pitch_tolerances)
from gearjax.presets import get_preset, get_train
from gearjax.random import draw_keys

REF = "tests/data/bgu-spur"
SPEED, LOAD = 40.0, 10.0
F_IN, F_OUT, F_MESH = SPEED, SPEED * 17 / 38, SPEED * 17
FS = 50_000.0
CASE = "s17_38_eccentricity20um"


def tone_fit(x, fs, h, span=2):
    """{(a, b): 0-peak amplitude} of the tones h F_MESH + a F_IN + b F_OUT, |a|, |b| <= span,
    by Hann-weighted least squares over the record."""
    x = np.asarray(x, np.float64)
    t = np.arange(x.size) / fs
    ab = [(a, b) for a in range(-span, span + 1) for b in range(-span, span + 1)]
    f = np.array([h * F_MESH + a * F_IN + b * F_OUT for a, b in ab])
    A = np.concatenate([np.cos(2 * np.pi * f[None, :] * t[:, None]), np.sin(2 * np.pi * f[None, :] * t[:, None])], 1)
    w = np.sqrt(np.hanning(x.size))
    c, *_ = np.linalg.lstsq(A * w[:, None], (x - x.mean()) * w, rcond=None)
    amp = np.hypot(c[: len(f)], c[len(f):])
    return dict(zip(ab, amp))


FIRST = {"in_lower": (-1, 0), "in_upper": (1, 0), "out_lower": (0, -1), "out_upper": (0, 1)}


def ref_orders():
    t = np.loadtxt(f"{REF}/{CASE}_orders.csv", delimiter=",", skiprows=1)
    return t[:, 2:7]          # mesh, in_lower, in_upper, out_lower, out_upper (vrt)


@pytest.fixture(scope="module")
def sim():
    # settle 0.25 s: 8 decay times of the slowest mode (104.9 Hz at zeta = 0.05: 30.3 ms);
    # record 0.25 s: 4.5 output-shaft revolutions, for the tone fits of its orders
    return Simulator(get_train("bgu_spur_17_38"), fs_hz=FS, duration_s=0.25, settle_s=0.25,
                     channels=("vertical", "horizontal"))


@pytest.fixture(scope="module")
def healthy(sim):
    return np.asarray(sim.run(SPEED, LOAD))


@pytest.fixture(scope="module")
def eccentric(sim):
    """20 um eccentricity on both wheels (the group's case), (channels, T)."""
    exc = modulated_excitations(sim, 1, eccentricity=Eccentricity.both(20.0), load_nm=LOAD)
    return np.asarray(sim.run_batch(np.array([SPEED]), np.array([LOAD]), exc))[0]


def test_eccentricity_term_is_the_group_models():
    """On the spur preset the displacement is e (sin(alpha + theta_out) - sin(alpha +
    theta_in)) with the nominal wheel angles theta = 2 pi tau / z, and the force is the GMS
    times it; phases shift each wheel's angle."""
    train = get_train("bgu_spur_17_38")
    ecc = eccentricity_excitation(train, Eccentricity.both(20.0))
    assert ecc.lookup == "nominal"                   # as the preset's deviation conventions
    tau = jnp.linspace(0.0, 646.0, 5001)
    alpha = math.radians(20.0)
    ref = eccentricity_displacement(alpha, 2 * np.pi * tau / 17, 2 * np.pi * tau / 38, 20e-6, 20e-6)
    assert np.allclose(ecc.displacement(tau), ref, rtol=0, atol=1e-12 * 20e-6)
    assert np.max(np.abs(ref)) > 30e-6             # both wheels add up at some angles
    k = np.asarray(ecc.gms)
    np.testing.assert_allclose(ecc.force(jnp.arange(4) * 1.0), k[0] * np.asarray(ecc.displacement(jnp.arange(4) * 1.0)))
    e2 = eccentricity_excitation(train, Eccentricity(10.0, 0.0, 90.0, 0.0))
    ref2 = -10e-6 * np.sin(alpha + 2 * np.pi * np.asarray(tau) / 17 + np.pi / 2)
    assert np.allclose(e2.displacement(tau), ref2, atol=1e-18)
    # periodic over the hunting period
    assert ecc.hunting_period == 646
    assert np.allclose(ecc.force(tau), ecc.force(tau + 646.0), rtol=1e-9)


def test_tone_fit_reproduces_the_reference_table():
    """The estimator on the reference's own 0.25 s copy gives its whole-record amplitudes of
    the five dominant harmonics' first sidebands within 3 % (measured: worst 0.56 %)."""
    sig = np.fromfile(f"{REF}/{CASE}_signal_short.f32", "<f4").reshape(-1, 4).astype(np.float64)
    ref = ref_orders()
    worst = 0.0
    for i in np.argsort(-ref[:, 0])[:5]:
        fit = tone_fit(sig[:, 0], 258_400.0, i + 1)
        for j, ab in enumerate(FIRST.values(), 1):
            worst = max(worst, abs(fit[ab] / ref[i, j] - 1))
    assert worst < 0.03


def test_eccentricity_against_the_group_model(eccentric):
    """20 um on both wheels: vibration RMS within 10 % of the reference (summary, full
    record; measured -3.1 % vrt and hrz) and of its 0.25 s copy (582.0 vs 584.3 g vrt); the
    first input- and output-shaft sidebands of the five dominant mesh harmonics (12-16)
    within 15 % (measured: worst -12.5 %, harmonic 13's upper input-shaft sideband)."""
    y = eccentric
    summ = dict(line.split() for line in open(f"{REF}/{CASE}_summary.txt") if len(line.split()) == 2)
    sig = np.fromfile(f"{REF}/{CASE}_signal_short.f32", "<f4").reshape(-1, 4).astype(np.float64)
    for k, name in ((0, "rms_vrt_g"), (1, "rms_hrz_g")):
        assert abs(np.std(y[k]) / float(summ[name]) - 1) < 0.10
        assert abs(np.std(y[k]) / np.std(sig[:, k]) - 1) < 0.10
    ref = ref_orders()
    dom = np.argsort(-ref[:, 0])[:5]
    assert sorted(int(i) + 1 for i in dom) == [12, 13, 14, 15, 16]
    errs = []
    for i in dom:
        fit = tone_fit(y[0], FS, i + 1)
        for j, ab in enumerate(FIRST.values(), 1):
            errs.append(fit[ab] / ref[i, j] - 1)
    assert max(abs(e) for e in errs) < 0.15, errs
    # the sidebands are the eccentricity's: ideal gears have none (reference: ~1e-8 g)
    assert np.std(y[0]) > 3 * 178.0


def test_zero_eccentricity_and_zero_pitch_leave_the_healthy_result(sim, healthy):
    """No eccentricity and f_pt = 0 add nothing (None); an explicit all-zero eccentricity
    force in the solve (the modulation path: run_batch with an EccentricityForce) leaves the
    healthy signal (`Simulator.run`, no excitation) unchanged to round-off (achieved
    1.1e-10 of the peak; asserted at 1e-6, the floor for round-off across CPUs; before:
    1e-9). The healthy signal itself against the group's model with ideal profiles
    (tests/data/bgu-spur/s17_38_ideal_summary.txt, the 0.95 s record, and its 0.25 s copy),
    instead of README's 178.1 / 64.8 g pinned before: RMS within 3 % (achieved -1.76 % on
    both vrt, 178.10 against 181.29 g, and hrz, 64.82 against 65.98 g; 1.7x margin)."""
    assert modulated_excitations(sim, 1, eccentricity=Eccentricity(), pitch=PitchErrorSpec(f_pt_um=0.0)) is None
    ecc = eccentricity_excitation(sim.train, Eccentricity(0.0, 0.0))
    exc = (jax.tree_util.tree_map(lambda v: v[None], ecc),)
    y = np.asarray(sim.run_batch(np.array([SPEED]), np.array([LOAD]), exc))[0]
    assert np.max(np.abs(y - healthy)) <= 1e-6 * np.abs(healthy).max(), np.max(np.abs(y - healthy))
    summ = dict(line.split() for line in open(f"{REF}/s17_38_ideal_summary.txt") if len(line.split()) == 2)
    sig = np.fromfile(f"{REF}/s17_38_ideal_signal_short.f32", "<f4").reshape(-1, 3).astype(np.float64)
    for k, name in ((0, "rms_vrt_g"), (1, "rms_hrz_g")):
        rms = float(np.std(healthy[k]))
        assert abs(rms / float(summ[name]) - 1) < 0.03, (name, rms, summ[name])
        assert abs(rms / np.std(sig[:, k]) - 1) < 0.03, (name, rms, np.std(sig[:, k]))


def test_pitch_tolerances_iso1328_2013():
    """Eqs. (5), (6) at m_n = 3 mm, d = 51 mm (the 17-tooth pinion): class 5 f_pT =
    0.051 + 1.2 + 5 = 6.251 -> 6.5 um, F_pT = 0.102 + 0.55 sqrt(51) + 2.1 + 12 = 18.13 -> 18 um;
    class 8 multiplies by 2 sqrt(2): 17.68 -> 18, 51.27 -> 51 (rounding: to 0.5 from 5 to
    10 um, to the integer above 10 um)."""
    assert pitch_tolerances(5, 3.0, 51.0) == (6.5, 18.0)
    assert pitch_tolerances(8, 3.0, 51.0) == (18.0, 51.0)
    assert pitch_tolerances(1, 3.0, 51.0) == (1.6, 4.5)      # 6.251 / 4 = 1.56 -> 1.6; 18.13 / 4 = 4.53 -> 4.5
    with pytest.raises(ValueError, match=r"pitch_grade = 12 is outside its valid range \[1, 11\]"):
        PitchErrorSpec(grade=12)
    with pytest.raises(ValueError, match=r"f_pt_um = -1\.0 is outside its valid range"):
        PitchErrorSpec(f_pt_um=-1.0)
    with pytest.raises(ValueError, match=r"give pitch_grade"):
        PitchErrorSpec()


def test_pitch_draws():
    """Per tooth, per draw: |single pitch| <= f_pt, the pitches close the circle, the total
    cumulative deviation (range) <= F_pT, draws reproducible from the key, homogeneous of
    degree one in the tolerances."""
    cfg = get_preset("bgu_spur_17_38")
    spec = PitchErrorSpec(f_pt_um=6.0, F_p_um=12.0)
    keys = draw_keys(4, np.arange(20))
    P, G = jax.vmap(lambda k: draw_pitch_deviations(k, cfg, spec))(keys)
    assert P.shape == (20, 17) and G.shape == (20, 38)
    for X in (np.asarray(P), np.asarray(G)):
        s = np.diff(np.concatenate([X[:, -1:], X], 1), axis=1)     # P_k - P_(k-1), cyclic
        assert np.abs(s).max() <= 6e-6 * (1 + 1e-12)
        assert np.abs(s.sum(1)).max() < 1e-18
        assert (X.max(1) - X.min(1)).max() <= 12e-6 * (1 + 1e-12)
        assert (X.max(1) - X.min(1)).max() > 6e-6                # a real cumulative deviation
    P2, G2 = jax.vmap(lambda k: draw_pitch_deviations(k, cfg, PitchErrorSpec(f_pt_um=12.0, F_p_um=24.0)))(keys)
    np.testing.assert_allclose(P2, 2 * P, rtol=1e-12)
    np.testing.assert_allclose(G2, 2 * G, rtol=1e-12)
    Pp, Gp = draw_pitch_deviations(keys[0], cfg, PitchErrorSpec(f_pt_um=6.0, wheels="pinion"))
    assert np.all(np.asarray(Gp) == 0) and np.any(np.asarray(Pp) != 0)


def test_pitch_sidebands_grow_linearly_with_f_pt(sim, healthy):
    """Pitch deviations of ISO classes 5 and 8 (f_pT 6.5 and 18 um on the pinion, 7 and 19 um
    on the gear; F_pT scaled with f_pT so that the draws are the same shape): the first
    input- and output-shaft sidebands of the dominant harmonics 14 and 15 are far above the
    healthy signal's (whose fitted values there, ~3 g, are the estimator's leakage of the
    carriers) and those of the modulation (signal minus the healthy one) grow as f_pt:
    amplitude ratio = f_pt ratio within 2 % (measured: within 0.72 %)."""
    cfg = sim.train.stages[0].geometry
    amps = []
    for grade in (5, 8):
        f, F = pitch_tolerances(grade, 3.0, 51.0)
        spec = PitchErrorSpec(f_pt_um=f, F_p_um=3 * f)
        exc = modulated_excitations(sim, 1, pitch=spec, seed=2)
        y = np.asarray(sim.run_batch(np.array([SPEED]), np.array([LOAD]), exc))[0, 0]
        amps.append(({h: tone_fit(y, FS, h) for h in (14, 15)},
                     {h: tone_fit(y - healthy[0], FS, h) for h in (14, 15)}))
    base = {h: tone_fit(healthy[0], FS, h) for h in (14, 15)}
    ratio = 18.0 / 6.5
    for h in (14, 15):
        for ab in FIRST.values():
            assert amps[0][0][h][ab] > 5 * base[h][ab]
            d5, d8 = amps[0][1][h][ab], amps[1][1][h][ab]
            assert abs(d8 / d5 / ratio - 1) < 0.02, (h, ab, d8 / d5)
    assert cfg.teeth_pinion == 17


def test_combine_and_validation():
    train = get_train("bgu_spur_17_38")
    e1 = eccentricity_excitation(train, Eccentricity(5.0, 0.0), lookup="mesh")
    e2 = eccentricity_excitation(train, Eccentricity(0.0, 7.0), lookup="mesh")
    s = combine_excitations(e1, None, e2)
    assert isinstance(s, SumExcitation) and s.lookup == "mesh"
    tau = jnp.linspace(0, 50, 333)
    np.testing.assert_allclose(s.force(tau), e1.force(tau) + e2.force(tau))
    assert combine_excitations(None, e1) is e1 and combine_excitations(None) is None
    e3 = eccentricity_excitation(train, Eccentricity(5.0, 0.0), lookup="nominal")
    with pytest.raises(ValueError, match="different phases"):
        combine_excitations(e1, e3)
    with pytest.raises(ValueError, match=r"pinion_eccentricity_um = -1\.0 is outside its valid range \[0\.0, 1000\.0\] um"):
        Eccentricity(-1.0)
    with pytest.raises(ValueError, match=r"gear_phase_deg = 400\.0 is outside its valid range \[-360\.0, 360\.0\] deg"):
        Eccentricity(1.0, 1.0, 0.0, 400.0)
    with pytest.raises(ValueError, match=r"stage = 1 is outside its valid range \[0, 0\]"):
        eccentricity_excitation(train, Eccentricity(1.0), stage=1)
    assert isinstance(e1, EccentricityForce)


# ---------------------------------------------------------------------- command line
def _run(args, capsys):
    import json

    from gearjax.cli.app import main

    rc = main(args)
    cap = capsys.readouterr()
    return rc, (json.loads(cap.out) if rc == 0 and "--json" in args else cap.out), cap.err


def test_cli_simulate_modulation_and_chain(sim, healthy, eccentric, tmp_path, capsys):
    """The CLI prints the API's numbers (to 1e-9): ideal gears, --eccentricity-um 20 (which
    raises the RMS), --pitch-grade 6 (pitch draws of seed 3); the chain options give a
    decimated float32 record. On the module's record (0.25 s after 0.25 s, vertical and
    horizontal): the same compiled programs as `sim`'s (before: 0.05 s records, three
    programs of their own)."""
    base = ["simulate", "--preset", "bgu_spur_17_38", "--duration-s", "0.25", "--settle-s", "0.25",
            "--channels", "vertical,horizontal", "--json"]
    rc, ideal, _ = _run(base, capsys)
    rc2, ecc, _ = _run(base + ["--eccentricity-um", "20"], capsys)
    assert rc == rc2 == 0
    for k, name in enumerate(("vertical", "horizontal")):
        assert ideal["rms_g"][name] == pytest.approx(np.std(healthy[k]), rel=1e-9)
        assert ecc["rms_g"][name] == pytest.approx(np.std(eccentric[k]), rel=1e-9)
    assert ecc["rms_g"]["vertical"] > 2.5 * ideal["rms_g"]["vertical"]
    rc, pit, _ = _run(base + ["--pitch-grade", "6", "--seed", "3"], capsys)
    exc = modulated_excitations(sim, 1, pitch=PitchErrorSpec(grade=6), seed=3, load_nm=LOAD)
    api = np.asarray(sim.run_batch(np.array([SPEED]), np.array([LOAD]), exc))[0]
    assert rc == 0 and pit["rms_g"]["vertical"] == pytest.approx(np.std(api[0]), rel=1e-9)
    assert pit["rms_g"]["vertical"] != pytest.approx(ideal["rms_g"]["vertical"], rel=1e-3)
    npz = tmp_path / "m.npz"
    rc, meas, _ = _run(base + ["--chain-resonance", "6000,0.05,1", "--snr-db", "10", "--decimate", "2", "--float32",
                               "--out", str(npz)], capsys)
    assert rc == 0 and meas["fs_hz"] == 25_000.0
    with np.load(npz) as z:
        assert z["vertical"].dtype == np.float32 and z["vertical"].shape == (1, 6250)


@pytest.mark.parametrize("args, needle", [
    (["--eccentricity-um", "-3"], "--eccentricity-um = -3.0 is outside its valid range [0.0, 1000.0] um"),
    (["--eccentricity-gear-um", "5000"], "--eccentricity-gear-um = 5000.0 is outside its valid range"),
    (["--eccentricity-phase-deg", "10"], "--eccentricity-phase-deg needs --eccentricity-um"),
    (["--pitch-grade", "0"], "--pitch-grade = 0 is outside its valid range [1, 11]"),
    (["--chain-resonance", "abc"], "--chain-resonance 'abc' must be FREQ_HZ[,ZETA[,GAIN]]"),
    (["--chain-resonance", "100,-1"], "--chain-resonance[0].zeta = -1.0 is outside its valid range"),
    (["--snr-db", "500"], "--snr-db = 500.0 is outside its valid range [-40.0, 200.0] dB"),
    (["--decimate", "0"], "--decimate = 0 is outside its valid range [1, 1024]"),
])
def test_cli_bad_modulation_options_one_line_exit_2(args, needle, capsys):
    rc, _, err = _run(["simulate", "--preset", "bgu_spur_17_38"] + args, capsys)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and needle in lines[0], lines


def test_cli_pitch_class_outside_the_standard_scope(capsys):
    """ISO 1328-1:2013 covers m_n >= 0.5 mm: a class on a finer module is refused before
    anything is built."""
    rc, _, err = _run(["simulate", "--preset", "khk", "--module-mm", "0.4", "--bore-radius-mm", "2", "--pitch-grade", "5"],
                      capsys)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "module_mm = 0.4 is outside its valid range [0.5, 70.0] mm" in lines[0], lines


def test_helical_projection_and_second_stage():
    """Helical (khk): the offset projects on the normal line of action, so a wheel's
    displacement amplitude is e cos(beta_b) (hx^2 + hy^2 = cos^2 beta_b); a two-stage
    train's second stage (mirrored mesh) keeps that amplitude."""
    for name, stage in (("khk", 0), ("phm09_helical", 1)):
        train = get_train(name)
        pair = train.stages[stage].geometry.to_runtime()
        cb = math.cos(float(pair.beta_b))
        e = eccentricity_excitation(train, Eccentricity(10.0, 0.0), stage=stage)
        np.testing.assert_allclose(np.asarray(e.hx) ** 2 + np.asarray(e.hy) ** 2, cb**2, rtol=1e-12)
        tau = jnp.linspace(0.0, float(e.teeth[0]), 4001)
        assert float(jnp.max(jnp.abs(e.displacement(tau)))) == pytest.approx(10e-6 * cb, rel=1e-5)
        assert cb < 1.0 - 1e-3
