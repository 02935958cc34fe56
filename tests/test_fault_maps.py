"""The faulted-slice maps (`gearjax.mesh.faults.fault_slice_maps`) behind the `gms --fault`
and `errors --fault` figures: which strips a fault changes, and when, against the fault's
geometry (breakage plane, helix lag of a face band), and their consistency with the
faulty GMS; the two CLI figures."""
import json

import jax
import numpy as np
import pytest

from gearjax.mesh import faults as F
from gearjax.mesh.stiffness import GMSOptions
from gearjax.presets import get_preset, gms_options_for


def test_breakage_strips_follow_the_cut_plane():
    """bgu spur, gear tooth chipped (height 5 mm, extent 12 mm, tip loss 3 mm): while the
    gear's contact point is within 3 mm of its tip every strip is out of contact; below,
    the strips z < z_cut = e (x_c - (x_tip - h)) / h are (the plane's trace at the contact
    height), the others whole."""
    cfg = get_preset("bgu_spur_17_38")
    opts = gms_options_for("bgu_spur_17_38")
    h, e, tip = 5.0, 12.0, 3.0
    f = F.ToothBreakage(wheel="gear", tooth=0, height_mm=h, extent_mm=e, tip_loss_mm=tip)
    n_s = 60
    m, = F.fault_slice_maps(cfg, [f], opts, n_lead=400, n_strips=n_s)
    ratio = np.asarray(m.ratio)                               # spur: every strip at the same lam
    assert m.wheel == "gear" and m.tooth == 0 and ratio.shape == (400, n_s)
    pair = cfg.to_runtime()
    geo = F._wheel_geometry(pair, "gear", opts, 4001)
    lam = np.linspace(0.0, 1.0, 400)
    depth_mm = (float(geo["x_tip"]) - np.interp(lam, np.asarray(geo["lam"]), np.asarray(geo["x"]))) * 1e3
    lost = np.mean(ratio < 0.5, axis=1)                       # share of the face out of contact
    partial = np.sum((ratio > 1e-9) & (ratio < 1 - 1e-9), axis=1)    # strips the plane's trace crosses
    tip_zone = depth_mm < tip - 0.05
    assert np.all(lost[tip_zone] == 1.0) and tip_zone.sum() > 100
    below = depth_mm > tip + 0.05
    z_cut = np.clip(e * (h - depth_mm[below]) / h, 0.0, e)
    assert np.max(np.abs(lost[below] - z_cut / cfg.face_width_mm)) <= 1.0 / n_s + 1e-9
    assert np.max(partial[below]) <= 2      # the strips at the trace (interpolated between grid cells); the rest cut or whole
    assert lost[below][0] == pytest.approx(e * (h - tip) / h / cfg.face_width_mm, abs=1.0 / n_s)


def test_helical_band_strips_lag_with_the_helix():
    """khk, a spall with lost contact over the band 2-6 mm of gear tooth 0: only the band's
    strips change, each while its contact point is in the spall, and strip z enters that
    window eps_beta (z - z_0) / W mesh cycles after the first band strip (the helix lag)."""
    cfg = get_preset("khk")
    opts = GMSOptions()
    f = F.FaceFault(wheel="gear", tooth=0, start=0.3, end=0.6, depth_coef=0.5, band_mm=(2.0, 6.0))
    n_lead = 2000
    m, = F.fault_slice_maps(cfg, [f], opts, n_lead=n_lead, n_strips=40)
    ratio, z, t = np.asarray(m.ratio), np.asarray(m.z_mm), np.asarray(m.mesh_periods)
    changed = np.nan_to_num(ratio, nan=1.0) < 1 - 1e-6
    band = (z > 2.0) & (z < 6.0)
    assert not changed[:, ~band].any() and changed[:, band].any(axis=0).all()
    first = np.array([t[np.argmax(changed[:, j])] for j in np.nonzero(band)[0]])
    pair = cfg.to_runtime()
    lag = float(pair.eps_beta) * (z[band] - z[band][0]) / cfg.face_width_mm
    dt = t[1] - t[0]
    assert np.max(np.abs((first - first[0]) - lag)) <= 2 * dt
    assert np.all(np.diff(first) > 0)


def test_slice_map_agrees_with_the_faulty_gms():
    """Spur, smooth mode: the faulted pair's width-mean strip ratio times its healthy
    stiffness is the faulty GMS's change at the same phase (one implementation): at phases
    where only the faulted pair is in contact, k_faulty / k_healthy = mean(ratio)."""
    cfg = get_preset("bgu_spur_17_38")
    opts = gms_options_for("bgu_spur_17_38")
    f = F.FaceFault(wheel="gear", tooth=0, start=0.2, end=0.8, depth_coef=0.5, band_mm=(0.0, 6.0))
    m, = F.fault_slice_maps(cfg, [f], opts, n_lead=300)
    t = np.asarray(m.mesh_periods)
    k, h, _ = (np.asarray(a) for a in jax.jit(lambda x: F.faulty_gms_at(cfg, [f], x, opts))(t))
    eps = float(cfg.to_runtime().eps_alpha)
    single = (t > eps - 1 + 0.02) & (t < 0.98)               # the pair alone in mesh
    assert single.sum() > 50
    mean_ratio = np.nanmean(np.asarray(m.ratio), axis=1)
    np.testing.assert_allclose(k[single] / h[single], mean_ratio[single], rtol=2e-3)
    assert np.min(mean_ratio[single]) < 0.8                    # the spall does lower it


def test_kept_contact_recess_is_the_deviation():
    """A kept-contact spall's strips stay in contact (their stiffness lowered only by the
    thinner section, Eqs. 8-10) and carry the recess as a negative deviation; outside the
    band the strips are healthy and the deviation is 0."""
    cfg = get_preset("bgu_spur_17_38")
    f = F.FaceFault(wheel="gear", tooth=0, start=0.2, end=0.8, depth_um=20.0, band_mm=(0.0, 3.0), contact="kept")
    m, = F.fault_slice_maps(cfg, [f], gms_options_for("bgu_spur_17_38"), n_lead=200, n_strips=30)
    dev, z = np.asarray(m.deviation_um), np.asarray(m.z_mm)
    ratio = np.asarray(m.ratio)
    assert np.nanmax(np.abs(ratio[:, z > 3.0] - 1.0)) < 1e-9
    assert 0.95 < np.nanmin(ratio[:, z < 3.0]) < 1.0 - 1e-4     # in contact, on a thinner section
    assert np.nanmax(np.abs(dev[:, z > 3.0])) == 0.0
    assert np.nanmin(dev[:, z < 3.0]) < -20.0                 # below the chord: deeper than depth_um


def test_cli_errors_and_gms_fault_figures(tmp_path, capsys):
    """`errors --fault` and `gms --fault` print the API's numbers for the same inputs (the
    same computation in the same process: 1e-9 relative) and draw their figures; a bad
    fault is refused before any work."""
    from gearjax.cli.app import main
    from gearjax.mesh.deviations import ProfileErrorSpec, draw_profile_errors
    from gearjax.presets import deviation_conventions_for
    from gearjax.mesh.excitation import force_over_hunting_period, mesh_excitation

    rel = 1e-9
    spec = "spall:wheel=gear,tooth=1,start=0.2,end=0.8,depth_um=20,band_mm=0:4,contact=kept"
    cfg, opts = get_preset("bgu_spur_17_38"), gms_options_for("bgu_spur_17_38")
    faults = F.check_faults(cfg, [F.parse_fault(spec)])
    fg = F.faulty_gms(cfg, faults, opts, 32)            # the fault period at 32 points per mesh, as both commands
    k, h, force = (np.asarray(a) for a in (fg.gms, fg.healthy, fg.force))
    png = tmp_path / "e.png"
    assert main(["errors", "--preset", "bgu_spur_17_38", "--grade", "6", "--n-per-mesh", "32", "--fault", spec,
                 "--plot", str(png), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    # one gear tooth (of 38) faulted: the fault period is 38 meshes
    assert out["faults"] == [F.fault_spec(F.parse_fault(spec))] and out["fault_period_meshes"] == 38
    assert out["fault_force_peak_N"] == pytest.approx(float(np.max(np.abs(force))), rel=rel)
    assert out["fault_force_rms_N"] == pytest.approx(float(np.sqrt(np.mean(force**2))), rel=rel)
    assert out["fault_force_peak_N"] > 0 and png.stat().st_size > 10_000
    conv = deviation_conventions_for("bgu_spur_17_38")     # the grade-6 draw of seed 0 beside the fault
    err = draw_profile_errors(jax.random.key(0), cfg, ProfileErrorSpec(grade=6, source="bgu", conventions=conv))
    f = np.asarray(force_over_hunting_period(mesh_excitation(cfg, err, opts, conventions=conv), 32)[1])
    assert out["excitation_rms_N"] == pytest.approx(float(np.sqrt(np.mean(f**2))), rel=rel)
    assert out["excitation_peak_N"] == pytest.approx(float(np.max(np.abs(f))), rel=rel)
    png2 = tmp_path / "g.png"
    assert main(["gms", "--preset", "bgu_spur_17_38", "--n-points", "32", "--fault", spec, "--plot", str(png2),
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["plot"] == str(png2) and png2.stat().st_size > 10_000
    assert out["n_periods"] == 38
    for key, v in (("gms_min_N_per_m", k.min()), ("gms_max_N_per_m", k.max()), ("gms_mean_N_per_m", k.mean()),
                   ("healthy_mean_N_per_m", h.mean()), ("fault_force_max_N", np.abs(force).max())):
        assert out[key] == pytest.approx(float(v), rel=rel), key
    assert out["gms_mean_N_per_m"] < out["healthy_mean_N_per_m"]     # the kept-contact spall softens the tooth
    # a bad fault is refused before any work, one line, exit 2, no figure
    bad = tmp_path / "bad.png"
    assert main(["errors", "--preset", "bgu_spur_17_38", "--fault", "missing:tooth=99", "--plot", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "tooth" in err and not bad.exists()
