"""gearjax.features: closed forms (an amplitude-modulated mesh tone), a local fault's
signature on its own wheel, the gradient in x, the tach path, and bad input."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from _fd import richardson
from gearjax.features import feature_names, feature_vector, features

FS, SP, ZP, ZG = 50_000.0, 10.0, 17, 38          # 17:38 at 10 rps: mesh 170 Hz, gear 4.47 rps
T = np.arange(int(FS * 1.0)) / FS                 # 1 s: 4 whole gear revolutions
F_MESH, F_GEAR = ZP * SP, SP * ZP / ZG


def _am(m):
    """A mesh tone modulated once per gear revolution (depth m)."""
    return (1 + m * np.cos(2 * np.pi * F_GEAR * T)) * np.sin(2 * np.pi * F_MESH * T)


def test_amplitude_modulated_mesh_tone_closed_form():
    """(1 + m cos(gear angle)) sin(z_g gear angle) on the gear's TSA: harmonic amplitude 1,
    sidebands z_g +- 1 of m / 2 each, so mesh_h1 = 1 / sqrt(1/2 + m^2/4) and the sidebands'
    share (m / sqrt 2) / sqrt(1 + m^2 / 2); on the pinion's TSA the modulation (not
    synchronous with the pinion) averages out: its share is small. Achieved: 1.5e-11 and
    7e-13 relative (band-limited, oversampled, cubic order tracking): asserted at 1e-6,
    the floor for round-off across CPUs."""
    m = 0.3
    f = features(_am(m), FS, SP, ZP, ZG)
    assert float(f["gear_mesh_h1"]) == pytest.approx(1 / math.sqrt(0.5 + m**2 / 4), rel=1e-6)
    share = (m / math.sqrt(2)) / math.sqrt(1 + m**2 / 2)
    assert float(f["gear_sideband_h1"]) == pytest.approx(share, rel=1e-6)
    assert float(f["pinion_sideband_h1"]) < 0.02 * share
    assert float(f["pinion_mesh_h1"]) == pytest.approx(math.sqrt(2), rel=1e-4)    # a pure tone after averaging
    assert len(feature_names()) == feature_vector(f).shape[-1] == 2 * 11 + 2 + 35


def test_local_gear_fault_shows_on_the_gear():
    """A local fault on one gear tooth: the mesh tone loses half its amplitude for one
    tooth's passage once per gear revolution (noise added). The gear's TSA keeps it: fm4
    and peak_tooth well above a Gaussian difference signal's (3 and about 2); the pinion's
    averages it out (17:38: not synchronous); two records at once give each one's."""
    rng = np.random.default_rng(0)
    gear_angle = np.mod(F_GEAR * T, 1.0)
    dip = np.exp(-0.5 * ((gear_angle - 0.3) * ZG / 0.4) ** 2)           # about one tooth wide
    base = np.sin(2 * np.pi * F_MESH * T) + 0.05 * rng.standard_normal(T.size)
    faulty = np.sin(2 * np.pi * F_MESH * T) * (1 - 0.5 * dip) + 0.05 * rng.standard_normal(T.size)
    f = features(np.stack([base, faulty]), FS, SP, ZP, ZG)
    healthy, faulty = ({k: float(v[i]) for k, v in f.items()} for i in (0, 1))
    assert faulty["gear_fm4"] > 10 and healthy["gear_fm4"] < 4
    assert faulty["gear_peak_tooth"] > 3 * healthy["gear_peak_tooth"]
    assert faulty["pinion_fm4"] < faulty["gear_fm4"] / 2
    assert faulty["gear_sideband_h1"] > 5 * healthy["gear_sideband_h1"]


def test_gradient_in_x_matches_finite_differences():
    """d (gear sideband share + gear fm4) / dx along a random direction v (|v| ~ 224, x's
    RMS 0.7): JAX against Richardson-extrapolated central differences (h = 1e-5): within
    1e-6 (achieved 4e-11)."""
    x0 = jnp.asarray(_am(0.3) + 0.01 * np.random.default_rng(1).standard_normal(T.size))
    v = jnp.asarray(np.random.default_rng(2).standard_normal(T.size))

    def g(x):
        f = features(x, FS, SP, ZP, ZG)
        return f["gear_sideband_h1"] + f["gear_fm4"]
    ad = jnp.vdot(jax.grad(g)(x0), v)
    fd = richardson(lambda d: g(x0 + d * v), 1e-5)
    assert float(ad) == pytest.approx(float(fd), rel=1e-6)


def test_tach_path_agrees_with_the_constant_speed_path():
    """A 1-pulse-per-revolution tach of the same constant speed: the cubic order tracking
    of the tach path against the linear one of the constant path, the closed-form
    features within 1e-6 (achieved 1.1e-13 .. 8.8e-12)."""
    x = _am(0.3)
    tach = (np.mod(SP * T, 1.0) < 0.5).astype(float)
    a, b = features(x, FS, SP, ZP, ZG), features(x, FS, z_pinion=ZP, z_gear=ZG, tach=tach)
    for k in ("gear_mesh_h1", "gear_sideband_h1", "pinion_mesh_h1"):
        assert float(b[k]) == pytest.approx(float(a[k]), rel=1e-6), k


@pytest.mark.parametrize("kw,name", [(dict(z_pinion=2), "z_pinion"), (dict(z_gear=None), "z_gear"),
                                     (dict(fs_hz=0.0), "fs_hz"), (dict(speed_rps=-1.0), "speed_rps"),
                                     (dict(bin_width=0.0), "bin_width"), (dict(x=np.zeros(8)), "x"),
                                     (dict(x=np.zeros(5000)), "revolutions of the gear")])
def test_bad_input_named(kw, name):
    args = dict(x=_am(0.1), fs_hz=FS, speed_rps=SP, z_pinion=ZP, z_gear=ZG) | kw
    with pytest.raises(ValueError, match=name):
        features(**args)


def test_the_sampling_rate_does_not_change_the_features():
    """The same vibration at 20 kHz and at 258.4 kHz (the group's rate), what an
    anti-aliased acquisition records at each (a 30 kHz line only at 258.4 kHz): a mesh tone
    modulated once per gear revolution with a one-tooth dip, and a line at 2.5 mesh orders.
    After the band limit every feature agrees: the indicators and ratios within 4e-5
    relative (achieved 1.8e-5, the gear's third mesh harmonic, nearly absent here: the
    cubic order tracking at 256 samples per period of the band's edge, and the 30 kHz
    line's leakage), the log10 spectrum bins within 1e-3 (0.23 % of a bin's power;
    achieved 5.1e-4 in the emptiest bin, 7e-8 of the power at 3.4-3.5 mesh orders).
    2x the achieved."""
    def rec(fs):
        t = np.arange(int(fs * 0.5)) / fs
        ga = np.mod(F_GEAR * t, 1.0)
        dip = np.exp(-0.5 * ((ga - 0.3) * ZG / 0.4) ** 2)
        return ((1 + 0.3 * np.cos(2 * np.pi * F_GEAR * t)) * np.sin(2 * np.pi * F_MESH * t) * (1 - 0.3 * dip)
                + (0.2 * np.sin(2 * np.pi * 30_000.0 * t) if fs > 60_000 else 0.0)
                + 0.05 * np.sin(2 * np.pi * 2.5 * F_MESH * t + 0.3))
    a, b = features(rec(20_000.0), 20_000.0, SP, ZP, ZG), features(rec(258_400.0), 258_400.0, SP, ZP, ZG)
    for k in a:
        if k.startswith("spectrum"):
            assert float(b[k]) == pytest.approx(float(a[k]), abs=1e-3), k
        else:
            assert float(b[k]) == pytest.approx(float(a[k]), rel=4e-5), k


def test_the_floor_makes_identical_teeth_gaussian_and_keeps_a_missing_tooth():
    """A noise-free mesh tone (every tooth the same): its difference signal d vanishes, and
    fm4 / peak_tooth are ratios of round-off. With floor = 0.1 the gear's d is the floor
    alone: residual = 0.1 (1e-6), fm4 and the envelope kurtosis those of the documented
    sequence (white, PCG64 seed 0, mesh harmonics and first sidebands removed), near a
    Gaussian's 3 and a Rayleigh envelope's 3.245. One tooth's passage lost (the tone at
    zero over about one tooth, d 0.13 of the TSA's RMS) stays far above the floor's
    indicators (fm4 48 -> 21 with the floor, peak_tooth 32 -> 21); a fault half as
    deep (d 0.065, under the floor) is mostly buried (fm4 48 -> 7)."""
    from gearjax.diagnostics import difference_signal_jnp, envelope_jnp, kurtosis_jnp

    tone = np.sin(2 * np.pi * F_MESH * T)
    f0, f1 = features(tone, FS, SP, ZP, ZG, floor=0.1), features(tone, FS, SP, ZP, ZG)
    assert float(f0["gear_residual"]) == pytest.approx(0.1, rel=1e-6)
    assert float(f1["gear_residual"]) < 1e-6
    spr = 1 << int(math.ceil(math.log2(max(2.5 * 6.5 * ZG, 256))))
    g = np.random.default_rng(0).standard_normal(spr)
    g = np.asarray(difference_signal_jnp(jnp.asarray(g - g.mean()), ZG, None, 1))
    assert float(f0["gear_fm4"]) == pytest.approx(float(kurtosis_jnp(g)), rel=1e-6)
    assert float(f0["gear_envelope_kurtosis"]) == pytest.approx(float(kurtosis_jnp(envelope_jnp(g))), rel=1e-6)
    assert 2.5 < float(f0["gear_fm4"]) < 3.5 and 2.7 < float(f0["gear_envelope_kurtosis"]) < 3.8
    dip = np.exp(-0.5 * ((np.mod(F_GEAR * T, 1.0) - 0.3) * ZG / 0.4) ** 2)
    for depth, above in ((1.0, True), (0.5, False)):
        a, b = features(tone * (1 - depth * dip), FS, SP, ZP, ZG, floor=0.1), features(tone * (1 - depth * dip), FS, SP, ZP, ZG)
        assert (float(b["gear_residual"]) > 0.1) == above
        assert float(b["gear_fm4"]) > 40                                   # without the floor: the same shape
        if above:
            assert float(a["gear_fm4"]) > 5 * float(f0["gear_fm4"])
            assert float(a["gear_peak_tooth"]) > 8 * float(f0["gear_peak_tooth"])
        else:
            assert float(a["gear_fm4"]) < 0.2 * float(b["gear_fm4"])
    with pytest.raises(ValueError, match="floor"):
        features(tone, FS, SP, ZP, ZG, floor=-0.1)


def test_numpy_and_jax_records_give_the_same_features():
    """A NumPy record takes the NumPy path wherever a shape depends on the record's length
    (no program compiled per length: docs/learning.md, memory); a JAX record the traced
    path. The same AM tone with noise, floor 0.1: every feature equal to 1e-6 (achieved:
    1e-13; the two paths sum in different orders, so only the cross-CPU floor is asserted)."""
    x = _am(0.3) + 0.01 * np.random.default_rng(4).standard_normal(T.size)
    a, b = features(x, FS, SP, ZP, ZG, floor=0.1), features(jnp.asarray(x), FS, SP, ZP, ZG, floor=0.1)
    for k in feature_names():
        np.testing.assert_allclose(float(a[k]), float(b[k]), rtol=1e-6, atol=1e-9, err_msg=k)
