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
    synchronous with the pinion) averages out: its share is small. Achieved: 2.6e-8 and
    1e-9 relative (the linear order tracking attenuates the three lines alike): asserted at
    1e-6, the floor for round-off across CPUs."""
    m = 0.3
    f = features(_am(m), FS, SP, ZP, ZG)
    assert float(f["gear_mesh_h1"]) == pytest.approx(1 / math.sqrt(0.5 + m**2 / 4), rel=1e-6)
    share = (m / math.sqrt(2)) / math.sqrt(1 + m**2 / 2)
    assert float(f["gear_sideband_h1"]) == pytest.approx(share, rel=1e-6)
    assert float(f["pinion_sideband_h1"]) < 0.02 * share
    assert float(f["pinion_mesh_h1"]) == pytest.approx(math.sqrt(2), rel=1e-4)    # a pure tone after averaging
    assert len(feature_names()) == feature_vector(f).shape[-1] == 2 * 11 + 2 + 35


def test_local_gear_fault_shows_on_the_gear():
    """A short impulse once per gear revolution (one gear tooth) on a mesh tone with noise:
    the gear's TSA keeps it (fm4 and peak_tooth well above a Gaussian's 3 and 1.x), the
    pinion's averages it out; two records at once give the features of each."""
    rng = np.random.default_rng(0)
    base = np.sin(2 * np.pi * F_MESH * T) + 0.05 * rng.standard_normal(T.size)
    hit = np.zeros_like(T)
    for k in range(5):
        i = int(round((k + 0.3) / F_GEAR * FS))
        if i + 40 < T.size:
            hit[i:i + 40] += 2.0 * np.hanning(40) * np.sin(2 * np.pi * 3000 * np.arange(40) / FS)
    f = features(np.stack([base, base + hit]), FS, SP, ZP, ZG)
    healthy, faulty = ({k: float(v[i]) for k, v in f.items()} for i in (0, 1))
    assert faulty["gear_fm4"] > 10 and healthy["gear_fm4"] < 4
    assert faulty["gear_peak_tooth"] > 3 * healthy["gear_peak_tooth"]
    assert faulty["pinion_fm4"] < faulty["gear_fm4"] / 2
    assert faulty["record_kurtosis"] > healthy["record_kurtosis"]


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
    features within 1e-6 (achieved 1.4e-10 .. 2.5e-8)."""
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
