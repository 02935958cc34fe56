"""Tests for gearjax.signals (synthetic signals with analytically known answers)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import jv

from gearjax import signals as S

FS = 20_000.0
PPR = 10


def ramp_record(f0=20.0, f1=25.0, T=4.0, fs=FS):
    """Shaft angle (rev) under a linear speed ramp f0 -> f1 Hz, tach with PPR pulses/rev.

    The tach is a smooth pulse train whose mid-level crossings are exactly at
    angles k/PPR (finite rise time, like a real optical/magnetic pickup)."""
    t = np.arange(int(T * fs)) / fs
    theta = f0 * t + 0.5 * (f1 - f0) / T * t**2
    tach = 2.5 + 2.5 * np.tanh(3.0 * np.sin(2 * np.pi * PPR * theta))
    speed = f0 + (f1 - f0) * t / T
    return t, theta, tach, speed


# carrier at order 16, AM at 1 order (index m), PM at 3 orders (index beta).
# Jacobi-Anger: cos(a + b sin c) = sum_n J_n(b) cos(a + n c), so the spectrum is
# 16 + 3n (amp A|J_n|) and 16 + 3n +- 1 (amp A m/2 |J_n|); these never coincide.
A, M, BETA = 1.3, 0.2, 0.1
EXPECTED = {
    16: A * jv(0, BETA),
    13: A * jv(1, BETA), 19: A * jv(1, BETA),
    10: A * jv(2, BETA), 22: A * jv(2, BETA),
    15: A * M / 2 * jv(0, BETA), 17: A * M / 2 * jv(0, BETA),
    12: A * M / 2 * jv(1, BETA), 14: A * M / 2 * jv(1, BETA),
    18: A * M / 2 * jv(1, BETA), 20: A * M / 2 * jv(1, BETA),
}


def am_pm(theta):
    return A * (1 + M * np.cos(2 * np.pi * theta)) * np.cos(
        2 * np.pi * 16 * theta + BETA * np.sin(2 * np.pi * 3 * theta))


def _amp_at(orders, amps, k):
    i = int(np.argmin(np.abs(orders - k)))
    assert abs(orders[i] - k) < 1e-6, "integer orders must fall exactly on bins"
    return amps[i]


@pytest.mark.parametrize("source", ["tach", "speed"])
def test_am_pm_sidebands_recovered_under_speed_ramp(source):
    _, theta, tach, speed = ramp_record()
    x = am_pm(theta)
    kw = {"tach": tach} if source == "tach" else {"speed_rps": speed}
    r = S.angular_resample(x, FS, samples_per_rev=256, **kw)
    assert r.n_rev == 89          # 90 rev recorded, cut to whole revs after 1st pulse
    assert r.x.size == r.n_rev * 256
    o, a = S.order_spectrum(r.x, 256)
    for k, want in EXPECTED.items():
        assert _amp_at(o, a, k) == pytest.approx(want, rel=0.01), k
    # nothing else of significance (e.g. order 21 = 16+3+... is empty)
    assert _amp_at(o, a, 21) < 1e-3 * A


def test_without_angular_resampling_the_ramp_smears_the_carrier():
    """Guard that the test above is sensitive: a constant-speed assumption fails."""
    _, theta, _, _ = ramp_record()
    x = am_pm(theta)
    r = S.angular_resample(x, FS, speed_rps=22.5, samples_per_rev=256)
    o, a = S.order_spectrum(r.x, 256)
    assert _amp_at(o, a, 16) < 0.5 * EXPECTED[16]


def test_tach_edges_subsample_accuracy():
    _, theta, tach, _ = ramp_record()
    te = S.tach_edges(tach, FS)
    # true crossing times: theta(t) = k/PPR, solve quadratic
    k = np.round(np.interp(te, np.arange(theta.size) / FS, theta) * PPR)
    a2, b = 0.5 * 5.0 / 4.0, 20.0
    t_true = (-b + np.sqrt(b * b + 4 * a2 * k / PPR)) / (2 * a2)
    assert np.max(np.abs(te - t_true)) < 0.02 / FS
    assert te.size == 900         # pulses at 0, 0.1, ..., 89.9 rev


def test_order_spectrum_amplitude_and_output_normalisation():
    spr, n_rev = 128, 10
    th = np.arange(spr * n_rev) / spr
    x = 0.7 * np.sin(2 * np.pi * 16 * th + 0.3) + 0.2 * np.cos(2 * np.pi * 0.2 * th) + 5.0
    o, a = S.order_spectrum(x, spr)
    assert o[1] == pytest.approx(1 / n_rev)
    assert _amp_at(o, a, 16) == pytest.approx(0.7, rel=1e-6)
    assert _amp_at(o, a, 0.2) == pytest.approx(0.2, rel=1e-6)
    assert a[0] == pytest.approx(0.0, abs=1e-12)            # mean removed
    oh, ah = S.order_spectrum(x, spr, window="hann")
    assert _amp_at(oh, ah, 16) == pytest.approx(0.7, rel=1e-6)
    oo, ao = S.order_spectrum(x, spr, normalise_to="output", ratio=5.0)
    assert _amp_at(oo, ao, 80) == pytest.approx(0.7, rel=1e-6)   # order 16 input = 80 output
    assert _amp_at(oo, ao, 1.0) == pytest.approx(0.2, rel=1e-6)  # output shaft order 1
    with pytest.raises(ValueError, match="ratio"):
        S.order_spectrum(x, spr, normalise_to="output")
    with pytest.raises(ValueError, match="normalise_to"):
        S.order_spectrum(x, spr, normalise_to="idler")


def test_mesh_harmonic_amplitudes_table():
    spr, n_rev = 256, 4
    th = np.arange(spr * n_rev) / spr
    x = np.cos(2 * np.pi * 16 * th) + 0.5 * np.cos(2 * np.pi * 32 * th) \
        + 0.1 * np.cos(2 * np.pi * 15 * th) + 0.05 * np.cos(2 * np.pi * 33 * th)
    o, a = S.order_spectrum(x, spr)
    tgt, amp = S.mesh_harmonic_amplitudes(o, a, 16, 2, sidebands=1, sideband_spacing=1.0)
    np.testing.assert_allclose(tgt, [[15, 16, 17], [31, 32, 33]])
    np.testing.assert_allclose(amp, [[0.1, 1.0, 0.0], [0.0, 0.5, 0.05]], atol=1e-12)
    with pytest.raises(ValueError, match="n_harmonics"):
        S.mesh_harmonic_amplitudes(o, a, 16, 0)
    with pytest.raises(ValueError, match="outside"):
        S.mesh_harmonic_amplitudes(o, a, 16, 20)


@pytest.mark.parametrize("n_rev", [16, 64, 256])
def test_tsa_noise_falls_as_inverse_sqrt_revolutions(n_rev):
    spr, sigma = 4096, 1.0
    rng = np.random.default_rng(n_rev)
    th = np.arange(spr * n_rev) / spr
    periodic = np.sin(2 * np.pi * 16 * th) + 0.3 * np.cos(2 * np.pi * 3 * th)
    avg = S.tsa(periodic + rng.normal(0, sigma, th.size), spr)
    resid = avg - periodic[:spr]
    # mean of spr squared N(0, sigma^2/n_rev) samples: relative std of the RMS is
    # 1/sqrt(2 spr) = 1.1 %; 5 sigma tolerance = 5.5 %
    assert np.sqrt(np.mean(resid**2)) == pytest.approx(sigma / np.sqrt(n_rev), rel=5.5e-2)


def test_tsa_uses_whole_revolutions_only():
    x = np.r_[np.tile([1.0, 2.0, 3.0, 4.0], 3), 100.0, 100.0]
    np.testing.assert_allclose(S.tsa(x, 4), [1, 2, 3, 4])


def test_regular_and_difference_signal():
    spr = 256
    th = np.arange(spr) / spr
    mesh = np.cos(2 * np.pi * 16 * th) + 0.4 * np.sin(2 * np.pi * 32 * th)
    sb = 0.2 * np.cos(2 * np.pi * 17 * th)
    other = 0.1 * np.cos(2 * np.pi * 5 * th) + 0.05 * np.sin(2 * np.pi * 40 * th)
    tsa_sig = 2.0 + mesh + sb + other
    np.testing.assert_allclose(S.regular_signal(tsa_sig, 16, 2), 2.0 + mesh, atol=1e-12)
    np.testing.assert_allclose(S.regular_signal(tsa_sig, 16, 2, sidebands=1), 2.0 + mesh + sb, atol=1e-12)
    np.testing.assert_allclose(S.difference_signal(tsa_sig, 16, 2), other, atol=1e-12)
    np.testing.assert_allclose(S.difference_signal(tsa_sig, 16, 2, shaft_orders=5),
                               0.05 * np.sin(2 * np.pi * 40 * th), atol=1e-12)
    with pytest.raises(ValueError, match="Nyquist"):
        S.regular_signal(tsa_sig, 16, 9)


def test_condition_indicators():
    th = np.arange(4096) / 4096
    sine = 3.0 * np.sin(2 * np.pi * 7 * th) + 1.0
    assert S.kurtosis(sine) == pytest.approx(1.5, rel=1e-6)
    assert S.crest_factor(sine) == pytest.approx(np.sqrt(2), rel=1e-6)
    gauss = np.random.default_rng(0).normal(size=200_000)
    assert S.fm4(gauss) == pytest.approx(3.0, abs=0.05)        # std of estimate ~0.011
    # FM0: cos u + 0.5 cos 2u = c + c^2 - 0.5 (c = cos u) spans -0.75 (c=-1/2) .. 1.5 (c=1),
    # p-p 2.25, over the mesh-harmonic sum 1.5 -> 1.5 (min sampled to within 1e-4)
    tsa_sig = np.cos(2 * np.pi * 16 * th) + 0.5 * np.cos(2 * np.pi * 32 * th)
    assert S.fm0(tsa_sig, [1.0, 0.5]) == pytest.approx(1.5, rel=1e-4)
    assert S.fm0(tsa_sig, mesh_order=16, n_harmonics=2) == pytest.approx(1.5, rel=1e-4)
    spike = np.zeros(1000)
    spike[10] = 1.0
    assert S.fm4(spike) > 100
    with pytest.raises(ValueError, match="difference"):
        S.fm4(np.ones(10))


def test_rms_broadband_and_band_limited():
    fs, n = 10_000.0, 10_000
    t = np.arange(n) / fs
    x = 0.5 + 2.0 * np.sin(2 * np.pi * 100 * t) + 1.0 * np.sin(2 * np.pi * 1500 * t)
    assert S.rms(x) == pytest.approx(np.sqrt(2.5), rel=1e-6)
    assert S.rms(x, remove_mean=False) == pytest.approx(np.sqrt(2.75), rel=1e-6)
    assert S.rms(x, fs, band=(50, 200)) == pytest.approx(np.sqrt(2), rel=1e-6)
    assert S.rms(x, fs, band=(1000, 5000)) == pytest.approx(np.sqrt(0.5), rel=1e-6)
    assert S.rms(x, fs, band=(50, 200), method="butter") == pytest.approx(np.sqrt(2), rel=1e-3)
    with pytest.raises(ValueError, match="fs"):
        S.rms(x, band=(1, 2))
    with pytest.raises(ValueError, match="band"):
        S.rms(x, fs, band=(200, 50))
    with pytest.raises(ValueError, match="method"):
        S.rms(x, fs, band=(50, 200), method="fir")


def test_rms_jnp_matches_and_differentiates():
    fs = 1000.0
    t = np.arange(1000) / fs
    x = 1.0 + np.sin(2 * np.pi * 50 * t) + 0.5 * np.sin(2 * np.pi * 300 * t)
    assert float(S.rms_jnp(x)) == pytest.approx(S.rms(x), rel=1e-6)
    assert float(S.rms_jnp(x, fs, band=(100, 400))) == pytest.approx(S.rms(x, fs, band=(100, 400)), rel=1e-6)
    g = jax.grad(lambda s: S.rms_jnp(s * jnp.asarray(x)))(2.0)
    assert float(g) == pytest.approx(S.rms(x), rel=1e-6)      # d/ds rms(s x) = rms(x)
    spr = 64
    th = np.arange(spr * 3) / spr
    amps = S.order_amplitudes_jnp(0.8 * np.cos(2 * np.pi * 5 * th), spr, [5.0, 6.0])
    np.testing.assert_allclose(np.asarray(amps), [0.8, 0.0], atol=1e-12)


def test_welch_psd_integrates_to_variance():
    x = np.random.default_rng(1).normal(0, 2.0, 100_000)
    f, p = S.welch_psd(x, 1000.0, nperseg=1024)
    assert f[-1] == pytest.approx(500.0)
    assert np.trapezoid(p, f) == pytest.approx(4.0, rel=0.03)


def test_input_validation_names_parameter():
    x = np.zeros(100)
    with pytest.raises(ValueError, match="fs"):
        S.angular_resample(x, -1.0, speed_rps=10.0)
    with pytest.raises(ValueError, match="tach or speed_rps"):
        S.angular_resample(x, 100.0)
    with pytest.raises(ValueError, match="samples_per_rev"):
        S.angular_resample(x, 100.0, speed_rps=10.0, samples_per_rev=2.5)
    with pytest.raises(ValueError, match="rising edges"):
        S.angular_resample(x, 100.0, tach=np.zeros(100))
    with pytest.raises(ValueError, match="x "):
        S.rms(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="x_angle"):
        S.tsa([1.0, np.nan, 2.0], 2)
    with pytest.raises(ValueError, match="mesh_order"):
        S.regular_signal(np.zeros(64), 0, 1)


def test_plots_smoke(tmp_path):
    import pandas as pd

    from gearjax.plots import signals as P
    o = np.linspace(0, 60, 601)
    a = np.exp(-((o - 16) ** 2))
    ax = P.plot_order_spectrum(o, a, [16, 32], (1.0, 0.2))
    labels = {line.get_label() for line in ax.get_lines()}
    assert {"mesh harmonics", "input-shaft sidebands", "output-shaft sidebands"} <= labels
    ax.figure.savefig(tmp_path / "os.png")
    P.plot_overlay((o, a), (o, 0.9 * a)).figure.savefig(tmp_path / "ov.png")
    tab = pd.DataFrame({"channel": ["input"] * 4, "load_label": ["High", "High", "Low", "Low"],
                        "measured_input_speed_hz": [30, 40, 29.5, 39.5], "rms_g": [0.3, 0.4, 0.6, 0.8]})
    ax = P.plot_rms_vs_speed(tab)
    assert len(ax.get_lines()) == 2
    assert (tmp_path / "os.png").stat().st_size > 0
