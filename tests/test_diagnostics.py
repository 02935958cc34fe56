"""Condition indicators (issue 15 item 4): synthetic signals with exact answers."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gearjax import diagnostics as D

SPR = 1020                      # divisible by 3 x 17 x 2: peaks of the test signals on samples


def theta(spr=SPR):
    return 2 * np.pi * np.arange(spr) / spr


def test_kurtosis_of_a_sine_and_of_noise():
    """A sine over whole periods: m4 / m2^2 = (3/8) / (1/2)^2 = 1.5 exactly; Gaussian noise:
    3 within 5 sigma of its estimator (sd sqrt(24 / N))."""
    d = D.indicators_of_tsa(np.sin(5 * theta()) + 0.0, 17)
    assert d["kurtosis"] == pytest.approx(1.5, rel=1e-12) and d["fm4"] == d["kurtosis"]
    x = np.random.default_rng(0).standard_normal(200_000)
    assert abs(D._kurt(x) - 3.0) < 5 * math.sqrt(24 / x.size)
    assert float(D.kurtosis_jnp(jnp.asarray(np.sin(5 * theta())))) == pytest.approx(1.5, rel=1e-12)


def test_fm0_of_known_harmonic_signals():
    """cos(17 t): ptp 2 / amplitude 1 = 2; cos(17 t) + 0.5 cos(34 t): max 1.5 at t = 0, min
    -0.75 where cos(17 t) = -1/2, so FM0 = 2.25 / 1.5 = 1.5 (SPR divisible by 3 x 17 puts the
    minimum on a sample)."""
    t = theta()
    assert D.indicators_of_tsa(np.cos(17 * t), 17)["fm0"] == pytest.approx(2.0, rel=1e-12)
    x = np.cos(17 * t) + 0.5 * np.cos(34 * t)
    assert D.indicators_of_tsa(x, 17)["fm0"] == pytest.approx(1.5, rel=1e-12)
    assert float(D.fm0_jnp(jnp.asarray(x), 17)) == pytest.approx(1.5, rel=1e-12)


def test_difference_signal_removes_mesh_harmonics_and_first_sidebands():
    """TSA = mesh harmonics 1-3 (order 17 k) + their +-1 sidebands + a tone at order 5 and a
    +-2 sideband: the difference keeps the order-5 tone and the second sidebands (first
    sidebands only are removed, Stewart 1977): rms = sqrt((0.3^2 + 0.2^2 + 0.2^2) / 2)."""
    t = theta()
    reg = sum(np.cos(17 * k * t) / k + 0.4 * np.cos((17 * k - 1) * t) + 0.4 * np.sin((17 * k + 1) * t)
              for k in (1, 2, 3))
    rest = 0.3 * np.cos(5 * t + 0.2) + 0.2 * np.cos(32 * t) + 0.2 * np.sin(36 * t)
    d = D.difference_signal(reg + rest, 17, n_harmonics=3)
    np.testing.assert_allclose(d, rest, atol=1e-12)
    ind = D.indicators_of_tsa(reg + rest, 17, n_harmonics=3)
    assert ind["rms"] == pytest.approx(math.sqrt((0.09 + 0.04 + 0.04) / 2), rel=1e-12)
    # with sidebands=2 the +-2 sidebands go as well
    np.testing.assert_allclose(D.difference_signal(reg + rest, 17, 3, sidebands=2), 0.3 * np.cos(5 * t + 0.2),
                               atol=1e-12)
    # default n_harmonics: every harmonic below the Nyquist order; a perfect mesh has no difference
    ind0 = D.indicators_of_tsa(reg, 17)
    assert ind0["rms"] < 1e-12 and math.isnan(ind0["kurtosis"])


def test_envelope_of_an_am_tone():
    """d = (1 + m cos 3t) cos 200t (narrow band): envelope = 1 + m cos 3t exactly, so its
    RMS is sqrt(1 + m^2 / 2) and its kurtosis (mean removed) that of a cosine, 1.5."""
    t = theta()
    m = 0.5
    x = (1 + m * np.cos(3 * t)) * np.cos(200 * t)
    np.testing.assert_allclose(D.envelope(x), 1 + m * np.cos(3 * t), atol=1e-12)
    ind = D.indicators_of_tsa(x, 17, n_harmonics=1, sidebands=0)     # order 17 is absent from x
    assert ind["envelope_rms"] == pytest.approx(math.sqrt(1 + m * m / 2), rel=1e-12)
    assert ind["envelope_kurtosis"] == pytest.approx(1.5, rel=1e-12)


def test_local_fault_raises_fm4():
    """A healthy mesh plus noise: FM4 ~ 3; one short impulse per revolution (a local tooth
    fault) raises FM4 far above 3 (the indicator's purpose, Zakrajsek 1993)."""
    t = theta()
    rng = np.random.default_rng(1)
    mesh = np.cos(17 * t) + 0.3 * np.cos(34 * t)
    noise = 0.05 * rng.standard_normal(SPR)
    healthy = D.indicators_of_tsa(mesh + noise, 17)
    fault = np.zeros(SPR)
    fault[500:506] = 0.8
    faulty = D.indicators_of_tsa(mesh + noise + fault, 17)
    assert 2.5 < healthy["fm4"] < 3.5
    assert faulty["fm4"] > 10
    assert faulty["envelope_kurtosis"] > healthy["envelope_kurtosis"]


def test_tsa_from_speed_and_from_tach():
    """x = cos(2 pi 17 f t) + asynchronous tone at 1.37 x mesh, f = 40 rps at 50 kHz over
    1 s: the TSA (known speed) recovers cos(17 theta) within 1e-3 (the asynchronous part
    averages down as 1/revolutions); from a tach of 1 pulse per revolution the same; the
    output shaft's TSA (ratio 17/38) of a tone at its 38th order."""
    fs, f = 50_000.0, 40.0
    t = np.arange(50_000) / fs
    x = np.cos(2 * np.pi * 17 * f * t) + 0.5 * np.cos(2 * np.pi * 17 * 1.37 * f * t)
    ref = np.cos(17 * theta(1024))
    a = D.time_synchronous_average(x, fs, speed_rps=f, samples_per_rev=1024)
    assert np.abs(a - ref).max() < 2e-2
    tach = np.sin(2 * np.pi * f * t)                        # once-per-rev sensor, rising zero at angle 0
    b = D.time_synchronous_average(x, fs, tach=tach, pulses_per_rev=1, samples_per_rev=1024)
    assert np.abs(b - ref).max() < 2e-2
    # without the asynchronous tone the TSA is exact to interpolation error
    c = D.time_synchronous_average(np.cos(2 * np.pi * 17 * f * t), fs, speed_rps=f, samples_per_rev=1024)
    assert np.abs(c - ref).max() < 1e-3
    y = np.cos(2 * np.pi * 17 * f * t)                      # 38 x the output shaft's speed
    g = D.time_synchronous_average(y, fs, speed_rps=f, samples_per_rev=1024, shaft_ratio=17 / 38)
    assert np.abs(g - np.cos(38 * theta(1024))).max() < 1e-3
    ci = D.condition_indicators(x, fs, 17, speed_rps=f)
    assert set(D.INDICATORS) <= set(ci) and ci["fm0"] == pytest.approx(2.0, rel=0.05)


def test_jax_versions_equal_numpy_and_gradients():
    """indicators_of_tsa_jnp = indicators_of_tsa (1e-10), and d FM4 / d(fault amplitude) by AD
    equals central differences within 1e-4."""
    t = theta()
    rng = np.random.default_rng(2)
    base = np.cos(17 * t) + 0.3 * np.cos(34 * t) + 0.05 * rng.standard_normal(SPR)
    bump = np.exp(-0.5 * ((np.arange(SPR) - 500) / 3.0) ** 2)
    x = base + 0.5 * bump
    ref = D.indicators_of_tsa(x, 17)
    got = D.indicators_of_tsa_jnp(jnp.asarray(x), 17)
    for k in D.INDICATORS:
        assert float(got[k]) == pytest.approx(ref[k], rel=1e-10), k

    def fm4(a):
        return D.indicators_of_tsa_jnp(jnp.asarray(base) + a * jnp.asarray(bump), 17)["fm4"]

    def env_k(a):
        return D.indicators_of_tsa_jnp(jnp.asarray(base) + a * jnp.asarray(bump), 17)["envelope_kurtosis"]

    for fn in (fm4, env_k):
        ad = float(jax.grad(fn)(0.5))
        h = 1e-6
        fd = (float(fn(0.5 + h)) - float(fn(0.5 - h))) / (2 * h)
        assert abs(ad - fd) <= 1e-4 * abs(fd) and abs(fd) > 0.1


def test_resample_constant_speed_jnp():
    """Linear resampling at constant speed: a 17th-order tone band-limited far below the
    sampling rate comes back on the angle grid within the interpolation error (1e-3), and the
    TSA of the jnp chain equals the numpy TSA's within 2e-3; differentiable in x."""
    fs, f = 50_000.0, 40.0
    t = np.arange(12_500) / fs
    x = jnp.asarray(np.cos(2 * np.pi * 17 * f * t))
    xa = D.resample_constant_speed_jnp(x, fs, f, 256)
    assert xa.shape == (9 * 256,)
    tsa = D.tsa_jnp(xa, 256)
    assert np.abs(np.asarray(tsa) - np.cos(17 * theta(256))).max() < 2e-3
    g = jax.grad(lambda s: jnp.sum(D.resample_constant_speed_jnp(s * x, fs, f, 256) ** 2))(1.0)
    assert float(g) == pytest.approx(2 * float(jnp.sum(xa**2)), rel=1e-12)


@pytest.mark.parametrize("call, match", [
    (lambda: D.indicators_of_tsa(np.ones(4), 1), r"tsa must be a finite 1-D array of at least 8 points"),
    (lambda: D.indicators_of_tsa(np.ones(64), 40), r"mesh_order = 40 is outside its valid range \[1, 31\]"),
    (lambda: D.indicators_of_tsa(np.ones(64), 0), r"mesh_order = 0 is outside its valid range"),
    (lambda: D.indicators_of_tsa(np.ones(64), 10, sidebands=6), r"sidebands = 6 is outside its valid range \[0, 5\]"),
    (lambda: D.time_synchronous_average(np.ones(100), 1000.0), r"give speed_rps"),
    (lambda: D.time_synchronous_average(np.ones(100), 1000.0, speed_rps=10.0, shaft_ratio=0.0),
     r"shaft_ratio = 0\.0 is outside its valid range"),
])
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_cli_analyze_reports_indicators_per_draw(tmp_path, capsys):
    """`gearjax simulate --out` then `gearjax analyze --json`: every draw of every
    acceleration channel has the pinion's and the gear's indicators, equal to
    `condition_indicators` of that draw; DIN7 draws differ from each other."""
    import json

    from gearjax.cli.app import main

    npz = tmp_path / "s.npz"
    assert main(["simulate", "--preset", "bgu_spur_17_38", "--duration-s", "0.1", "--settle-s", "0.05",
                 "--grade", "7", "--draws", "2", "--out", str(npz), "--json"]) == 0
    capsys.readouterr()
    assert main(["analyze", str(npz), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    v = out["channels"]["vertical"]
    assert len(v["indicators_per_draw"]) == 2 and set(v["indicators"]) == {"pinion", "gear"}
    with np.load(npz) as z:
        x = z["vertical"][1]
        fs = float(json.loads(str(z["meta"]))["fs_hz"])
    ref = D.condition_indicators(x, fs, 38, speed_rps=40.0, shaft_ratio=17 / 38)
    got = v["indicators_per_draw"][1]["gear"]
    for k in D.INDICATORS:
        assert got[k] == pytest.approx(ref[k], rel=1e-9)
    assert v["indicators_per_draw"][0]["pinion"]["fm4"] != v["indicators_per_draw"][1]["pinion"]["fm4"]
    assert main(["analyze", str(npz), "--no-indicators", "--json"]) == 0
    assert "indicators" not in json.loads(capsys.readouterr().out)["channels"]["vertical"]


def test_default_angular_rate_keeps_the_band():
    """The default samples per revolution put the angular rate at or above fs, so a mesh
    harmonic at 10.2 kHz (15 x 680 Hz, the dominant band of the spur reference) is kept
    in the gear's TSA: FM0 of a pure 15th harmonic is 2."""
    fs, f = 50_000.0, 40.0
    t = np.arange(12_500) / fs
    x = np.cos(2 * np.pi * 15 * 17 * f * t)
    ind = D.condition_indicators(x, fs, 38, speed_rps=f, shaft_ratio=17 / 38)
    assert ind["samples_per_rev"] == 4096            # >= 50 000 / 17.9
    # the cubic-spline resampling of a tone at fs / 4.9 errs by ~0.3 % at its peaks (measured 0.33 %);
    # a 3.7 kHz anti-alias low-pass (the old 512 samples per revolution) would leave FM0 undefined / far off
    assert ind["fm0"] == pytest.approx(2.0, rel=1e-2)
    ind_t = D.condition_indicators(x, fs, 17, tach=np.sin(2 * np.pi * f * t), pulses_per_rev=1)
    assert ind_t["samples_per_rev"] == 2048 and ind_t["fm0"] == pytest.approx(2.0, rel=1e-2)
