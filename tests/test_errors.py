"""Random per-tooth profile errors (Eqs. 14-16)."""
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from gearjax.mesh.deviations import ProfileErrorSpec, draw_profile_errors, e_wheel, profile_coordinates, wheel_profiles
from gearjax.presets import get_preset

KHK = get_preset("khk")
SPUR = get_preset("bgu_spur_17_38")


@pytest.fixture(scope="module")
def many():
    """10 000 draws on the spur preset (17:38), small profile grid."""
    spec = ProfileErrorSpec(grade=7, n_profile=8)
    keys = jax.random.split(jax.random.key(123), 10_000)
    return jax.jit(jax.vmap(lambda k: draw_profile_errors(k, SPUR, spec)))(keys)


def test_scatter_uniform_within_10_percent(many):
    for w, nom_n in ((many.pinion, 2.5), (many.gear, 3.5)):        # z = 17 < 20, z = 38
        for arr, nom in ((w.f_Ha, 9e-6), (w.f_f, 11e-6), (w.n, nom_n)):
            x = np.asarray(arr[:, 0]) / nom - 1.0          # tooth 0 over 10 000 draws
            assert x.min() >= -0.1 and x.max() <= 0.1
            assert x.min() < -0.099 and x.max() > 0.099     # the whole +-10 % band is used
            assert stats.kstest(x, stats.uniform(-0.1, 0.2).cdf).pvalue > 1e-3
    # also independent across teeth of one draw
    x = np.asarray(many.gear.f_Ha[0]) / 9e-6 - 1.0
    assert np.all(np.abs(x) <= 0.1) and np.unique(x).size == 38


def test_phase_uniform_and_random_bounded(many):
    ph = np.asarray(many.pinion.phase[:, 3])
    assert stats.kstest(ph, stats.uniform(-np.pi, 2 * np.pi).cdf).pvalue > 1e-3
    r = np.asarray(many.gear.random)
    assert np.abs(r).max() <= 0.3e-6 and np.abs(r).max() > 0.299e-6
    assert stats.kstest(r[:, 5, 4] / 0.3e-6, stats.uniform(-1, 2).cdf).pvalue > 1e-3
    # a KS test that must fail: the scatter is not +-20 %
    x = np.asarray(many.pinion.f_Ha[:, 0]) / 9e-6 - 1.0
    assert stats.kstest(x, stats.uniform(-0.2, 0.4).cdf).pvalue < 1e-6


def test_deterministic_and_key_kinds():
    spec = ProfileErrorSpec()
    a = draw_profile_errors(jax.random.key(7), KHK, spec)
    b = draw_profile_errors(jax.random.key(7), KHK, spec)
    c = draw_profile_errors(jax.random.PRNGKey(7), KHK, spec)   # raw uint32 (2,) key
    d = draw_profile_errors(jax.random.key(8), KHK, spec)
    for x, y in ((a, b), (a, c)):
        assert all(np.array_equal(u, v) for u, v in zip(jax.tree.leaves(x), jax.tree.leaves(y)))
    assert not np.array_equal(a.pinion.random, d.pinion.random)
    assert a.pinion.f_Ha.shape == (20,) and a.gear.random.shape == (40, 100)


def test_ideal_and_grade0_are_exactly_zero():
    for spec in (ProfileErrorSpec(grade=0), ProfileErrorSpec.ideal(),
                 ProfileErrorSpec(grade=9, f_Ha_um=0.0, f_f_um=0.0, random_amplitude_um=0.0)):
        e = draw_profile_errors(jax.random.key(1), KHK, spec)
        ds = jnp.linspace(0, 1, 33)
        assert np.all(np.asarray(wheel_profiles(e, "pinion", ds)) == 0.0)
        assert np.all(np.asarray(wheel_profiles(e, "gear", ds)) == 0.0)


def test_e_wheel_is_eq14_with_scales():
    e = draw_profile_errors(jax.random.key(3), KHK, ProfileErrorSpec(n_profile=11))
    e = e.with_scales(f_Ha=2.0, f_f=0.5, random=3.0)
    ds = np.array([0.0, 0.05, 0.37, 0.5, 0.999, 1.0])
    w = e.gear
    t = 13
    grid = np.linspace(0, 1, 11)
    rnd = np.interp(ds, grid, np.asarray(w.random[t]))
    ref = (2.0 * float(w.f_Ha[t]) * ds
           + 0.5 * 0.5 * float(w.f_f[t]) * np.sin(2 * np.pi * float(w.n[t]) * ds + float(w.phase[t]))
           + 3.0 * rnd)
    np.testing.assert_allclose(np.asarray(e_wheel(e, "gear", t, ds)), ref, rtol=1e-6, atol=1e-20)
    # the random term is exactly the grid value at grid points
    np.testing.assert_allclose(
        np.asarray(e_wheel(e.with_scales(f_Ha=0.0, f_f=0.0, random=1.0), "gear", t, grid)),
        np.asarray(w.random[t]), rtol=1e-6)


def test_scales_are_traceable():
    e = draw_profile_errors(jax.random.key(3), KHK, ProfileErrorSpec())
    ds = jnp.linspace(0, 1, 17)

    def loss(s):
        return jnp.sum(e_wheel(e.with_scales(f_Ha=s), "pinion", 4, ds))

    g = jax.jit(jax.grad(loss))(1.3)
    np.testing.assert_allclose(float(g), float(e.pinion.f_Ha[4]) * float(jnp.sum(ds)), rtol=1e-6)
    # traced scale through draw_profile_errors(scales=...)
    f = jax.jit(lambda s: draw_profile_errors(jax.random.key(3), KHK, ProfileErrorSpec(),
                                              scales=(s, 1.0, 1.0)).scale_f_Ha)
    assert float(f(0.25)) == 0.25


def test_profile_coordinates():
    pair = KHK.to_runtime()
    lam = jnp.linspace(0, 1, 101)
    ds_p, ds_g = profile_coordinates(pair, lam, "line_of_action")
    np.testing.assert_allclose(ds_p, lam, atol=1e-12)
    np.testing.assert_allclose(ds_g, 1.0 - lam, atol=1e-12)
    # reference path: radii linear in lam, so ds is not; ends still 0/1 and the gear flipped
    sp = SPUR.to_runtime()
    ds_p, ds_g = profile_coordinates(sp, lam, "reference")
    assert abs(float(ds_p[0])) < 1e-12 and abs(float(ds_p[-1]) - 1) < 1e-12
    assert abs(float(ds_g[0]) - 1) < 1e-12 and abs(float(ds_g[-1])) < 1e-12
    p = sp.wheel("pinion")
    s0, s1 = sp.roll_limits()
    r0 = np.sqrt(float(p.r_base) ** 2 + float(s0) ** 2)
    r = r0 + 0.3 * (float(p.r_tip) - r0)
    expect = (np.sqrt(r**2 - float(p.r_base) ** 2) - float(s0)) / (float(s1) - float(s0))
    np.testing.assert_allclose(float(profile_coordinates(sp, 0.3, "reference")[0]), expect, rtol=1e-6)
    assert np.all(np.diff(np.asarray(ds_p)) > 0) and float(ds_p[30]) > 0.35   # not = lam


def test_vmap_over_keys():
    spec = ProfileErrorSpec(n_profile=16)
    keys = jax.random.split(jax.random.key(0), 5)
    batch = jax.vmap(lambda k: draw_profile_errors(k, KHK, spec))(keys)
    one = draw_profile_errors(keys[2], KHK, spec)
    np.testing.assert_array_equal(batch.gear.random[2], one.gear.random)


@pytest.mark.parametrize("key", [0, np.zeros(2), jnp.zeros(3, jnp.uint32),
                                 jax.random.split(jax.random.key(0), 2), "seed"])
def test_bad_key(key):
    with pytest.raises(ValueError, match="key"):
        draw_profile_errors(key, KHK, ProfileErrorSpec())


@pytest.mark.parametrize("kw, field", [
    (dict(grade=13), "grade"), (dict(grade=0, source="iso1328-2013"), "grade"),
    (dict(source="x"), "source"), (dict(scatter=-0.1), "scatter"), (dict(scatter=1.0), "scatter"),
    (dict(n_profile=1), "n_profile"), (dict(n_cycles=-1.0), "n_cycles"),
    (dict(scale_f_Ha=-1.0), "scale_f_Ha"), (dict(scale_random=float("nan")), "scale_random"),
    (dict(f_f_um=-2.0), "f_f_um"),
])
def test_bad_spec(kw, field):
    with pytest.raises(ValueError, match=field):
        ProfileErrorSpec(**kw)


def test_iso_source_uses_each_wheels_diameter():
    spec = ProfileErrorSpec(grade=7, source="iso1328-2013")
    tp, tg = spec.tolerances(KHK)       # m_n 2, d_p = 43.0, d_g = 86.0 mm
    assert (tp.f_Ha_um, tg.f_Ha_um) == (9.5, 10.0)   # (0.8 + 0.043 / 0.086 + 4) * 2 = 9.69 / 9.77
    tiny = KHK.replace(module_mm=0.4, bore_radius_mm=1.0)
    with pytest.raises(ValueError, match="module_mm"):
        draw_profile_errors(jax.random.key(0), tiny, spec)


# ------------------------------------------------------------------ conventions, helix slope (issue 13)
from gearjax.presets import deviation_conventions_for  # noqa: E402
from gearjax.mesh.deviations import (DeviationConventions,  # noqa: E402
                                     deviations_from_errors, helix_slope_tolerance_um, row_coordinates)


def test_helix_slope_tolerance_iso1328_2013():
    """ISO 1328-1:2013 Eq. (10): f_HbetaT = (0.05 sqrt(d) + 0.35 sqrt(b) + 4) sqrt(2)^(A-5),
    rounded (> 10 um: integer; 5-10 um: 0.5; < 5 um: 0.1). d 43 mm, b 20 mm: the class-5
    value 5.893 -> 6.0; class 7: 11.79 -> 12; class 3: 2.946 -> 2.9."""
    assert helix_slope_tolerance_um(5, 43.0, 20.0) == 6.0
    assert helix_slope_tolerance_um(7, 43.0, 20.0) == 12.0
    assert helix_slope_tolerance_um(3, 43.0, 20.0) == 2.9
    with pytest.raises(ValueError, match="grade"):
        helix_slope_tolerance_um(12, 43.0, 20.0)


def test_helix_slope_draw_leaves_the_profile_draw_unchanged():
    """Switching f_Hbeta on draws it from its own stream: the profile terms of the same key
    are bit-identical; f_Hbeta scatters +-10 % about the ISO value of each wheel."""
    a = draw_profile_errors(jax.random.key(4), KHK, ProfileErrorSpec(grade=7))
    b = draw_profile_errors(jax.random.key(4), KHK, ProfileErrorSpec(grade=7, helix_slope=True))
    for f in ("f_Ha", "f_f", "n", "phase", "random"):
        np.testing.assert_array_equal(getattr(a.pinion, f), getattr(b.pinion, f))
    assert np.all(np.asarray(a.gear.f_Hbeta) == 0.0)
    d_p = float(KHK.to_runtime().m_t) * 1e3 * 20
    nom = helix_slope_tolerance_um(7, d_p, 20.0) * 1e-6
    x = np.asarray(b.pinion.f_Hbeta) / nom - 1.0
    assert np.all(np.abs(x) <= 0.1) and np.unique(x).size == 20
    c = draw_profile_errors(jax.random.key(4), KHK, ProfileErrorSpec(grade=0, f_Hbeta_um=5.0))
    assert not ProfileErrorSpec(grade=0, f_Hbeta_um=5.0).is_ideal
    assert np.all(np.asarray(c.pinion.f_f) == 0) and float(jnp.max(c.gear.f_Hbeta)) <= 5.5e-6


def test_conventions_and_presets():
    assert DeviationConventions().analytic and not DeviationConventions.reference().analytic
    assert deviation_conventions_for("bgu_spur_17_38") == DeviationConventions.reference()
    assert deviation_conventions_for("bgu_spur_17_38", excitation_phase="mesh").excitation_phase == "mesh"
    with pytest.raises(ValueError, match="unknown deviation convention"):
        deviation_conventions_for("khk", nope=1)


@pytest.mark.parametrize("kw, field", [
    (dict(grid="arc"), "grid"), (dict(interpolation="cubic"), "interpolation"),
    (dict(excitation_phase="state"), "excitation_phase"),
])
def test_bad_conventions(kw, field):
    with pytest.raises(ValueError, match=field):
        DeviationConventions(**kw)


@pytest.mark.parametrize("kw, field", [
    (dict(helix_slope=1), "helix_slope"), (dict(f_Hbeta_um=-1.0), "f_Hbeta_um"),
    (dict(grade=12, helix_slope=True), "grade"), (dict(conventions="reference"), "conventions"),
])
def test_bad_spec_issue13(kw, field):
    with pytest.raises(ValueError, match=field):
        ProfileErrorSpec(**kw)


def test_rows_of_the_reference_grid():
    """The group's model samples Eq. 14 at 100 rows uniform in radius from the ICP to the
    tip, with s the roll fraction (tests/data/bgu-spur/README.md): the row's ds follows
    from its radius; the gear's "reference" rows are stored flipped."""
    pair = SPUR.to_runtime()
    ds = np.asarray(row_coordinates(pair, "pinion", 100, "radius"))
    p = pair.wheel("pinion")
    s0, s1 = (float(v) for v in pair.roll_limits())
    rb, rt = float(p.r_base), float(p.r_tip)
    r = np.linspace(np.sqrt(rb**2 + s0**2), rt, 100)
    np.testing.assert_allclose(ds, (np.sqrt(r**2 - rb**2) - s0) / (s1 - s0), rtol=1e-6, atol=1e-15)
    assert abs(ds[0]) < 1e-12 and abs(ds[-1] - 1.0) < 1e-12 and ds[10] > 0.15     # not uniform in ds
    g_rad = np.asarray(row_coordinates(pair, "gear", 100, "radius"))
    np.testing.assert_array_equal(np.asarray(row_coordinates(pair, "gear", 100, "reference")), g_rad[::-1])
    # the slope of the group's seed-11 DIN7 draw fits Eq. 14 on these rows, not on uniform ds
    e = draw_profile_errors(jax.random.key(0), SPUR, ProfileErrorSpec(grade=7, random_amplitude_um=0.0))
    dev = deviations_from_errors(e.with_scales(f_f=0.0), SPUR, "radius")
    np.testing.assert_allclose(np.asarray(dev.pinion[:, 2]), float(e.pinion.f_Ha[2]) * ds, rtol=1e-6, atol=1e-18)
