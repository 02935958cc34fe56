"""Mesh excitation sum_n k_n e_n over the hunting period (Eq. 17 with the GMS slices)."""
import json
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gearjax.mesh import stiffness as S
from gearjax.cli.app import main
from gearjax.mesh.deviations import ProfileErrorSpec, draw_profile_errors, e_wheel, ideal_profile_errors, profile_coordinates
from gearjax.mesh.excitation import build_excitation, draw_excitations, force_over_hunting_period, mesh_excitation, per_slice_error_map, quadrature_for, table_for
from gearjax.presets import get_preset, gms_options_for

KHK = get_preset("khk")
SPUR = get_preset("bgu_spur_17_38")
SMOOTH = S.GMSOptions()
PAPER = S.GMSOptions(method=S.PaperGMS())
SPUR_OPTS = gms_options_for("bgu_spur_17_38")        # reference path, pressure load angle

# jitted reference quantities from gearjax.mesh.stiffness
single_pair = eqx.filter_jit(S.single_pair_stiffness)
mesh_k = eqx.filter_jit(S.mesh_stiffness)


@pytest.fixture(scope="module")
def khk():
    pair = KHK.to_runtime()
    table = table_for(pair, SMOOTH)
    quad = quadrature_for(KHK, SMOOTH, table=table)
    err = draw_profile_errors(jax.random.key(42), KHK, ProfileErrorSpec())
    return pair, table, quad, err


def _const_errors(cfg, c_p, c_g):
    """Errors that are the constant c on every tooth (random term only)."""
    e = ideal_profile_errors(cfg)
    return eqx.tree_at(lambda q: (q.pinion.random, q.gear.random), e,
                       (jnp.full_like(e.pinion.random, c_p), jnp.full_like(e.gear.random, c_g)))


def test_ideal_is_exactly_zero(khk):
    pair, table, quad, _ = khk
    for spec in (ProfileErrorSpec.ideal(), ProfileErrorSpec(grade=0)):
        exc = build_excitation(quad, draw_profile_errors(jax.random.key(0), KHK, spec))
        assert np.all(np.asarray(exc.P) == 0.0) and np.all(np.asarray(exc.G) == 0.0)
        _, f = force_over_hunting_period(exc, 4)
        assert np.all(np.asarray(f) == 0.0)


@pytest.mark.parametrize("opts", [SMOOTH, PAPER], ids=["smooth", "paper"])
def test_constant_error_gives_stiffness_times_error(khk, opts):
    """e = c on every tooth: tooth curve = single-pair stiffness * c (at the table nodes),
    and the total force = GMS * (c_p + c_g) (to the lam_lead interpolation)."""
    pair, table, _, _ = khk
    exc = mesh_excitation(KHK, _const_errors(KHK, 2e-6, 1e-6), opts, table=table)
    ns = S.n_slices_for(KHK, opts) if opts.mode == "paper" else None
    lam = jnp.linspace(0.0, 1.0, exc.P.shape[-1]) * float(exc.lam_max)
    k = np.asarray(single_pair(pair, table, lam, opts, ns))
    np.testing.assert_allclose(np.asarray(exc.P[7]), 2e-6 * k, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(np.asarray(exc.G[31]), 1e-6 * k, rtol=1e-6, atol=1e-9)
    tau = jnp.linspace(0.0, 1.0, 40, endpoint=False) + 7.0
    gms = np.asarray(mesh_k(pair, table, tau, opts, exc.n_pairs, ns))
    np.testing.assert_allclose(np.asarray(exc.force(tau)), 3e-6 * gms, rtol=2e-3)


def test_spur_single_contact_equals_stiffness_times_summed_error():
    opts = SPUR_OPTS
    pair = SPUR.to_runtime()
    table = table_for(pair, opts)
    err = draw_profile_errors(jax.random.key(5), SPUR, ProfileErrorSpec(grade=8))
    exc = mesh_excitation(SPUR, err, opts, table=table)
    ea = float(pair.eps_alpha)                         # 1.609: single contact for tau - m in (0.609, 1)
    n = exc.P.shape[-1]
    ms, js = np.array([5, 100, 640]), np.array([120, 150, 135])
    lam_j = js / (n - 1)
    assert np.all(((ea - 1) / ea < lam_j) & (lam_j < 1 / ea))
    tau = ms + ea * lam_j
    k = np.asarray(single_pair(pair, table, jnp.asarray(lam_j), opts, None))
    ds_p, ds_g = profile_coordinates(pair, (tau - ms) / ea, opts.path)
    e = np.asarray(e_wheel(err, "pinion", ms % 17, ds_p)) + np.asarray(e_wheel(err, "gear", ms % 38, ds_g))
    assert np.all(np.abs(e) > 1e-7)
    np.testing.assert_allclose(np.asarray(exc.force(tau)), k * e, rtol=1e-6)
    # ... and the reference path really differs from uniform motion on the line of action
    assert np.max(np.abs(np.asarray(ds_p) - (tau - ms) / ea)) > 1e-2


def test_hunting_period_khk_common_factor(khk):
    """20:40 -> lcm 40 meshes (not 800): exact repeat after 40, none at a shorter shift."""
    *_, quad, err = khk
    exc = build_excitation(quad, err)
    assert exc.hunting_period == 40
    tau = jnp.arange(0, 40 * 8) / 8.0
    f0 = np.asarray(exc.force(tau))
    np.testing.assert_array_equal(np.asarray(exc.force(tau + 40.0)), f0)
    np.testing.assert_array_equal(np.asarray(exc.force(tau - 80.0)), f0)
    rms = np.sqrt(np.mean(f0**2))
    for s in range(1, 40):
        assert np.max(np.abs(np.asarray(exc.force(tau + s)) - f0)) > 1e-3 * rms, s


def test_hunting_period_spur_17_38():
    opts = SPUR_OPTS
    err = draw_profile_errors(jax.random.key(9), SPUR, ProfileErrorSpec())
    exc = mesh_excitation(SPUR, err, opts)
    assert exc.hunting_period == 646
    tau, f = force_over_hunting_period(exc, 4)
    f = np.asarray(f)
    f2 = np.asarray(exc.force(tau + 646.0))
    np.testing.assert_array_equal(f2, f)
    rms = np.sqrt(np.mean(f**2))
    ff = np.concatenate([f, f])
    diffs = [np.max(np.abs(ff[4 * s:4 * s + f.size] - f)) for s in range(1, 646)]
    assert min(diffs) > 1e-3 * rms          # includes shifts 17, 38, 34, 76, ...


def test_same_key_identical_and_vmap_equals_loop(khk):
    *_, quad, _ = khk
    spec = ProfileErrorSpec()
    keys = jax.random.split(jax.random.key(2024), 64)
    a = build_excitation(quad, draw_profile_errors(keys[3], KHK, spec))
    b = build_excitation(quad, draw_profile_errors(keys[3], KHK, spec))
    np.testing.assert_array_equal(a.P, b.P)
    np.testing.assert_array_equal(a.G, b.G)
    batch = draw_excitations(keys, KHK, spec, SMOOTH, quad=quad)
    assert batch.P.shape == (64, 20, 256) and batch.G.shape == (64, 40, 256)
    scale = float(jnp.max(jnp.abs(batch.P)))
    for i in range(64):
        one = build_excitation(quad, draw_profile_errors(keys[i], KHK, spec))
        np.testing.assert_allclose(batch.P[i], one.P, rtol=0, atol=1e-15 * scale)
        np.testing.assert_allclose(batch.G[i], one.G, rtol=0, atol=1e-15 * scale)
    # vmapped force of the batch
    tau = jnp.linspace(0, 40, 64)
    fb = jax.vmap(lambda e: e.force(tau))(batch)
    np.testing.assert_allclose(fb[11], build_excitation(quad, draw_profile_errors(keys[11], KHK, spec)).force(tau),
                               rtol=1e-6, atol=1e-12 * scale)


def test_smooth_vs_paper_khk(khk):
    pair, table, quad, err = khk
    fs = np.asarray(force_over_hunting_period(build_excitation(quad, err), 16)[1])
    fp = np.asarray(force_over_hunting_period(mesh_excitation(KHK, err, PAPER, table=table), 16)[1])
    rel = np.sqrt(np.mean((fs - fp) ** 2)) / np.sqrt(np.mean(fs**2))
    assert rel < 1e-2
    assert np.sqrt(np.mean(fs**2)) > 1e3             # grade 7 on khk: kN-scale excitation


def test_scales_enter_linearly(khk):
    *_, quad, err = khk
    tau = jnp.linspace(0, 3, 50)
    f1 = build_excitation(quad, err).force(tau)
    f2 = build_excitation(quad, err.with_scales(f_Ha=2.0, f_f=2.0, random=2.0)).force(tau)
    np.testing.assert_allclose(f2, 2.0 * f1, rtol=1e-6, atol=1e-9)
    # gradient w.r.t. a traced scale = the f_Ha-only force
    g = jax.grad(lambda s: jnp.sum(build_excitation(quad, err.with_scales(f_Ha=s)).force(tau)))(1.0)
    only = build_excitation(quad, err.with_scales(f_f=0.0, random=0.0)).force(tau)
    np.testing.assert_allclose(float(g), float(jnp.sum(only)), rtol=1e-6)


def test_error_map_and_plot(khk, tmp_path):
    pair, _, _, err = khk
    em = per_slice_error_map(KHK, err, SMOOTH, tooth_p=3, tooth_g=11)     # 200 x 60 (CLI sizes)
    ep, eg = np.asarray(em.e_pinion), np.asarray(em.e_gear)
    assert ep.shape == (200, 60)
    r = float(pair.eps_beta / pair.eps_alpha)
    zeta = (np.arange(60) + 0.5) / 60
    lam = np.asarray(em.lam_lead)[:, None] - zeta[None, :] * r
    out = (lam < 0) | (lam > 1)
    assert np.array_equal(np.isnan(ep), out) and np.array_equal(np.isnan(eg), out)
    assert np.isnan(ep[0]).all() and np.isnan(ep[-1]).all()
    i, k = np.nonzero(~out)
    # line of action: ds_pinion = lam, ds_gear = 1 - lam (the flip of Fig. 10); constant along the
    # face width: every slice of the tooth shows the same profile
    np.testing.assert_allclose(ep[i, k], np.asarray(e_wheel(err, "pinion", 3, lam[i, k])), rtol=1e-6,
                               atol=1e-18)
    np.testing.assert_allclose(eg[i, k], np.asarray(e_wheel(err, "gear", 11, 1.0 - lam[i, k])),
                               rtol=1e-6, atol=1e-18)
    png = tmp_path / "fig10.png"
    from gearjax._io import save_figure
    from gearjax.plots.errors import plot_error_map
    save_figure(plot_error_map(em), png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_errors(capsys, tmp_path):
    png = tmp_path / "e.png"
    assert main(["errors", "--grade", "7", "--seed", "1", "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["hunting_period_meshes"] == 40 and png.exists()
    assert abs(out["mean_f_Ha_um"]["pinion"] - 9.0) < 0.9 and out["excitation_rms_N"] > 0
    assert out["excitation_peak_N"] >= out["excitation_rms_N"]
    assert main(["errors", "--grade", "13"]) == 2
    assert "grade" in capsys.readouterr().err
    assert main(["errors", "--preset", "nope"]) == 2
    assert main(["errors", "--source", "iso1328-2013", "--grade", "0"]) == 2
    assert main(["errors", "--plot", str(tmp_path / "missing" / "x.png")]) == 2


def test_bad_input(khk):
    *_, err = khk
    with pytest.raises(ValueError, match="n_lead"):
        mesh_excitation(KHK, err, SMOOTH, n_lead=3)
    with pytest.raises(ValueError, match="tooth_p"):
        per_slice_error_map(KHK, err, SMOOTH, tooth_p=20)
    with pytest.raises(ValueError, match="n_per_mesh"):
        force_over_hunting_period(build_excitation(khk[2], err), 0)
    with pytest.raises(ValueError, match="n_profile"):
        mesh_excitation(KHK, draw_profile_errors(jax.random.key(0), KHK, ProfileErrorSpec(n_profile=10)),
                        SMOOTH, table=khk[1]) if False else build_excitation(
            khk[2], draw_profile_errors(jax.random.key(0), KHK, ProfileErrorSpec(n_profile=10)))
    with pytest.raises(ValueError, match="slice_width_um"):
        mesh_excitation(KHK, err, S.GMSOptions(method=S.PaperGMS(slice_width_um=30000.0)))


# ------------------------------------------------------------------ explicit deviations (issue 13)
from gearjax.mesh.deviations import (DeviationConventions, ToothDeviations, deviations_from_errors,  # noqa: E402
                                     row_positions, tooth_deviations)
from gearjax.mesh.excitation import (deviation_excitation, deviation_quadrature_for, profile_weights)  # noqa: E402


def test_spline_weights_are_the_not_a_knot_spline():
    """`profile_weights(..., "spline")` is the not-a-knot cubic spline (as MATLAB/Octave
    `spline`, the group's model): checked against scipy at off-grid points; "linear" is
    the piecewise-linear interpolant."""
    from scipy.interpolate import CubicSpline

    rng = np.random.default_rng(0)
    y = rng.normal(size=(100, 3))
    u = rng.uniform(0, 1, 57)
    x = np.linspace(0, 1, 100)
    w = np.asarray(profile_weights(jnp.asarray(u), 100, "spline"))
    np.testing.assert_allclose(w @ y, CubicSpline(x, y, axis=0, bc_type="not-a-knot")(u), rtol=1e-6, atol=1e-12)
    wl = np.asarray(profile_weights(jnp.asarray(u), 100, "linear"))
    np.testing.assert_allclose(wl @ y[:, 0], np.interp(u, x, y[:, 0]), rtol=1e-6, atol=1e-14)
    # a cubic is reproduced exactly by the not-a-knot spline (not by linear interpolation)
    c = 1 + x - 2 * x**2 + 3 * x**3
    np.testing.assert_allclose(w @ c, 1 + u - 2 * u**2 + 3 * u**3, rtol=1e-6)
    assert np.max(np.abs(wl @ c - (1 + u - 2 * u**2 + 3 * u**3))) > 1e-5


@pytest.mark.parametrize("opts", [SMOOTH, PAPER], ids=["smooth", "paper"])
def test_helical_constant_deviation_is_stiffness_times_deviation(khk, opts):
    """Deviations constant along the face width on a helical pair: a constant matrix c
    (any coordinate, any interpolation) gives tooth curves = single-pair stiffness * c,
    through the same Table-1 slices (paper) or loaded-width integral (smooth) as the GMS."""
    pair, table, _, _ = khk
    ns = S.n_slices_for(KHK, opts) if opts.mode == "paper" else None
    for coord, interp in (("roll", "linear"), ("radius", "spline"), ("reference", "spline")):
        dev = tooth_deviations(np.full((40, 20), 2e-6), np.full((40, 40), 1e-6), coord)
        exc = deviation_excitation(KHK, dev, opts, DeviationConventions(interpolation=interp), table=table,
                                   n_lead=256)
        lam = jnp.linspace(0.0, 1.0, 256) * float(exc.lam_max)
        k = np.asarray(single_pair(pair, table, lam, opts, ns))
        np.testing.assert_allclose(np.asarray(exc.P[4]), 2e-6 * k, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(np.asarray(exc.G[17]), 1e-6 * k, rtol=1e-6, atol=1e-6)


def test_helical_rows_reproduce_the_exact_quadrature(khk):
    """A draw sampled at 100 roll rows and interpolated (the deviation route) gives the
    excitation of the exact evaluation of Eq. 14 at every slice (the analytic route) to
    the interpolation error: 0.4 % (linear) and 0.03 % (spline) of the force RMS."""
    pair, table, quad, err = khk
    f0 = np.asarray(force_over_hunting_period(build_excitation(quad, err), 16)[1])
    dev = deviations_from_errors(err, KHK, "roll")
    rms = np.sqrt(np.mean(f0**2))
    out = {}
    for interp in ("linear", "spline"):
        exc = deviation_excitation(KHK, dev, SMOOTH, DeviationConventions(interpolation=interp), table=table,
                                   n_lead=256)
        f = np.asarray(force_over_hunting_period(exc, 16)[1])
        out[interp] = np.sqrt(np.mean((f - f0) ** 2)) / rms
    assert out["linear"] < 1e-2 and out["spline"] < 2e-3 and out["spline"] < out["linear"]


def test_row_positions_reference_path():
    """On the reference GMS path (contact radius linear in time) the radius rows are met
    uniformly in time, i.e. "radius" coordinates = "reference" ones with the gear flipped;
    on the line of action they are not."""
    pair = SPUR.to_runtime()
    lam = jnp.linspace(0, 1, 33)
    up, ug = row_positions(pair, lam, "radius", "reference")
    np.testing.assert_allclose(up, lam, atol=1e-12)
    np.testing.assert_allclose(ug, 1 - lam, atol=1e-12)
    up2, _ = row_positions(pair, lam, "radius", "line_of_action")
    assert np.max(np.abs(np.asarray(up2) - np.asarray(lam))) > 0.02
    ur, ugr = row_positions(pair, lam, "reference", "line_of_action")
    np.testing.assert_array_equal(ur, lam)
    np.testing.assert_array_equal(ugr, lam)


def test_helix_slope_term(khk):
    """f_Hbeta: each slice its own offset f_Hbeta (zeta - 1/2). Helical: the tooth curve is
    f_Hbeta sum_n k_n (zeta_n - 1/2) — checked slice by slice in paper mode, and smooth
    mode agrees with paper mode; it grows while the contact line enters (the loaded part
    lies at the leading end, zeta < 1/2: negative) and is antisymmetric over the pass.
    Spur: every slice loaded at once, the sum is exactly zero."""
    pair, table, _, _ = khk
    hb = 3e-6
    dev = tooth_deviations(np.zeros((20, 20)), np.zeros((20, 40)), "roll",
                           f_Hbeta_pinion=np.full(20, hb), f_Hbeta_gear=np.zeros(40))
    ep = deviation_excitation(KHK, dev, PAPER, table=table, n_lead=128)
    es = deviation_excitation(KHK, dev, SMOOTH, table=table, n_lead=128)
    ns = S.n_slices_for(KHK, PAPER)
    lam = np.linspace(0, 1, 128) * float(ep.lam_max)
    lam_n, k_n = S.paper_slices(pair, table, jnp.asarray(lam), PAPER, ns)
    zeta = np.arange(1, ns + 1) * 15e-6 / float(pair.width)
    np.testing.assert_allclose(np.asarray(ep.P[0]), hb * np.asarray(k_n) @ (zeta - 0.5), rtol=1e-6, atol=1e-9)
    p, s = np.asarray(ep.P[0]), np.asarray(es.P[0])
    assert np.max(np.abs(p)) > 50.0                                   # N: 94 N for 3 um on khk
    assert np.sqrt(np.mean((p - s) ** 2)) < 0.02 * np.sqrt(np.mean(p**2))
    assert s[10] < 0 and s[-11] > 0 and abs(np.sum(s)) < 0.05 * np.sum(np.abs(s))
    assert np.all(np.asarray(ep.G) == 0)
    spur = deviation_excitation(SPUR, tooth_deviations(np.zeros((20, 17)), np.zeros((20, 38)), "roll",
                                                       f_Hbeta_pinion=np.full(17, hb)), SPUR_OPTS)
    assert np.all(np.asarray(spur.P) == 0.0)


def test_excitation_lookup_phase_in_the_ode():
    """An excitation marked lookup "nominal" is evaluated at the nominal phase of the motor
    angle, one marked "mesh" at the stiffness' phase (the pinion state); a tabulated
    (`excitation_table`) excitation keeps its lookup."""
    from gearjax.dynamics.ode import OdeModel, PeriodicForce
    from gearjax.dynamics.assembly import assemble
    from gearjax.presets import get_train

    s = assemble(get_train("bgu_spur_17_38"), n_phase=64)
    dev = tooth_deviations(np.ones((10, 17)) * 1e-6, np.zeros((10, 38)), "reference")
    x = jnp.zeros(s.n).at[s.meshes[0].phase_dof].set(0.3)
    for lookup, expect in (("mesh", float(s.meshes[0].phase(x))), ("nominal", 40.0 * 17 * 1e-3)):
        exc = deviation_excitation(SPUR, dev, SPUR_OPTS, DeviationConventions(excitation_phase=lookup))
        assert exc.lookup == lookup and PeriodicForce.from_excitation(exc, 16).lookup == lookup
        m = OdeModel(system=s, speed_hz=jnp.asarray(40.0), load_nm=jnp.asarray(10.0), excitations=(exc,))
        tau_state = s.meshes[0].phase(x)
        assert float(m.excitation_phase(0, tau_state, 1e-3)) == pytest.approx(expect, rel=1e-6)
    assert OdeModel(system=s, speed_hz=jnp.asarray(40.0), load_nm=jnp.asarray(10.0),
                    excitations=(None,)).excitation_phase(0, 0.123, 1e-3) == 0.123
