"""Calibration with geometry overrides (a profile scan), held torques and oversampled
bases (issue 17 item 2): each against an independent construction."""
import math

import jax
import numpy as np
import pandas as pd
import pytest

import gearjax  # noqa: F401
from gearjax.calibrate import CalibrationConfig, CalibrationProblem
from gearjax.calibrate.problem import common_pairs
from gearjax.calibrate.scan import geometry_grid, scan_geometry

SPEEDS, LOADS, CH = (20.0, 40.0), (5.0, 20.0), ("vertical",)
BASE = dict(preset="bgu_spur_17_38", channels=CH, fs_hz=20_000.0, duration_s=0.02, settle_s=0.02, draws=1,
            progress=False, free=("damping", "error_scale", "gain"))


def _table(rms=1.0):
    return pd.DataFrame([dict(speed_rps=s, load_nm=L, channel=c, rms_g=rms) for s in SPEEDS for L in LOADS for c in CH])


@pytest.fixture(scope="module")
def problem():
    return CalibrationProblem(_table(), CalibrationConfig(**BASE))


def test_with_geometry_equals_a_fresh_problem(problem):
    """The rebuilt basis (on the problem's compiled structure) equals a problem built from
    scratch with that geometry, and differs from the nominal one."""
    g = {"module_mm": 3.3, "face_width_mm": 18.0}
    fresh = CalibrationProblem(_table(), CalibrationConfig(**BASE, geometry=g))
    moved = problem.with_geometry(g)
    assert moved.config.geometry == g
    G0 = problem.gram(problem.u0).X
    G1 = moved.gram(moved.u0).X
    G2 = fresh.gram(fresh.u0).X
    np.testing.assert_allclose(np.asarray(G1), np.asarray(G2), rtol=1e-6, atol=1e-6 * float(np.abs(G2).max()))
    assert float(np.abs(np.asarray(G1) - np.asarray(G0)).max()) > 1e-2 * float(np.abs(G0).max())


def test_basis_leaves_are_arrays(problem):
    """No Python-number leaves in the basis: eqx.filter_jit would make them static and
    compile once per geometry (the static mesh force per N m once was a float)."""
    leaves = jax.tree_util.tree_leaves(problem.with_geometry({"module_mm": 3.1}).basis)
    assert leaves and all(isinstance(x, jax.Array) for x in leaves)


def test_common_pairs_share_one_program_and_keep_the_statistics(problem):
    """Geometries whose excitations check 3 and 5 tooth pairs per instant (static: two
    compiled programs) widened to 5 by `common_pairs`: one tree structure, and the wider
    one's statistics equal its own to 1e-6 (the extra pairs are never in contact)."""
    qs = [problem.with_geometry(g) for g in ({"module_mm": 3.1}, {"helix_angle_deg": 30.0, "face_width_mm": 40.0})]
    assert [q.basis.excitations[0].n_pairs for q in qs] == [3, 5]
    ws = common_pairs(qs)
    assert [q.basis.excitations[0].n_pairs for q in ws] == [5, 5]
    assert jax.tree_util.tree_structure(ws[0].basis) == jax.tree_util.tree_structure(ws[1].basis)
    for q, w in zip(qs, ws):
        a, b = np.asarray(q.gram(q.u0).X), np.asarray(w.gram(w.u0).X)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-6 * float(np.abs(a).max()))


def test_scan_recovers_the_module(problem):
    """Synthetic data from the model at m = 3.15 mm (damping 0.05, error scale 1.3, gain 2):
    the profile scan over m = 2.85, 3.0, 3.15, 3.3 mm finds 3.15 with a zero loss and
    recovers the error scale and gain there."""
    truth = problem.with_geometry({"module_mm": 3.15})
    x = np.array([0.05, 1.3, 2.0])
    r = np.asarray(truth.residuals(truth.to_u(x)))                     # log model - log 1 per point
    meas = pd.DataFrame([dict(speed_rps=p.speed_rps, load_nm=float(p.load_label[:-2]), channel=CH[0],
                              rms_g=math.exp(r[i])) for i, p in truth.points.iterrows()])
    start = problem.with_measured(meas)
    u = start.to_u(np.array([0.05, 1.0, 1.0]))
    table, best, uf = scan_geometry(start, geometry_grid(module_mm=(2.85, 3.0, 3.15, 3.3)), u)
    assert list(table["module_mm"]) == [2.85, 3.0, 3.15, 3.3]
    i = int(table["loss"].idxmin())
    assert table.loc[i, "module_mm"] == 3.15 and table.loc[i, "loss"] < 1e-8
    assert table.drop(index=i)["loss"].min() > 1e-4
    v = best.params.values(uf)
    assert float(v["error_scale"]) == pytest.approx(1.3, rel=1e-3) and float(v["gain_vertical"]) == pytest.approx(
        2.0, rel=1e-3)


def _synthetic(problem, module_mm, x):
    """The measured table the model gives at module_mm and parameters x (damping, error
    scale, gain): log model - log 1 per point of the problem's unit table."""
    truth = problem.with_geometry({"module_mm": module_mm})
    r = np.asarray(truth.residuals(truth.to_u(np.asarray(x))))
    return pd.DataFrame([dict(speed_rps=p.speed_rps, load_nm=float(p.load_label[:-2]), channel=CH[0],
                              rms_g=math.exp(r[i])) for i, p in truth.points.iterrows()])


def test_scan_of_subsets_equals_their_own_scans(problem):
    """scan_geometry(subsets=...) (the leave-one-speed-out fits of studies/calibrate_phm09.py):
    a problem on one of the two speeds, scanned on the two-speed problem's solves, gives the
    table and best point of its own scan (its own solves at that speed); a subset with a
    speed the problem lacks, or another configuration, is refused."""
    meas = _synthetic(problem, 3.15, [0.05, 1.3, 2.0])
    meas.loc[meas["speed_rps"] == SPEEDS[0], "rms_g"] *= 1.2     # the full problem: no exact fit
    full = problem.with_measured(meas)
    sub = CalibrationProblem(meas[meas["speed_rps"] == SPEEDS[1]], CalibrationConfig(**BASE))
    grid = geometry_grid(module_mm=(3.0, 3.15))
    (t_full, _, _), (t_sub, best, u) = scan_geometry(full, grid, subsets=[sub])
    t_own, best_own, u_own = scan_geometry(sub, grid)
    cols = ["loss", "rms_loss", "error_scale", "gain_vertical"]
    np.testing.assert_allclose(t_sub[cols].to_numpy(), t_own[cols].to_numpy(), rtol=1e-6, atol=1e-9)
    assert t_sub.loc[1, "loss"] < 1e-8 < 1e-4 < t_full.loc[1, "loss"]     # the subset's data, not the problem's
    assert best.config.geometry == best_own.config.geometry
    np.testing.assert_allclose(np.asarray(u), np.asarray(u_own), rtol=1e-6, atol=1e-9)
    other = CalibrationProblem(_table().assign(speed_rps=30.0), CalibrationConfig(**BASE))
    with pytest.raises(ValueError, match="speed 30 rps is not among"):
        scan_geometry(full, grid, subsets=[other])
    alien = CalibrationProblem(meas, CalibrationConfig(**{**BASE, "draws": 2}))
    with pytest.raises(ValueError, match="same configuration"):
        scan_geometry(full, grid, subsets=[alien])


def test_held_torque_equals_the_fixed_torque_problem():
    """Free torque with the 20 N m label held: the loss at torque_5Nm = 5 equals that of the
    problem with both torques fixed (from the table), and only torque_5Nm is free."""
    fixed = CalibrationProblem(_table(), CalibrationConfig(**BASE))
    held = CalibrationProblem(_table(), CalibrationConfig(**{**BASE, "free": BASE["free"] + ("torque",)},
                                                          torques={"20Nm": 20.0, "5Nm": 8.0}, hold_torques=("20Nm",)))
    assert held.names == fixed.names + ("torque_5Nm",)
    x = np.array([0.04, 1.2, 1.5])
    lf = float(fixed.loss(fixed.to_u(x)))
    lh = float(held.loss(held.to_u(np.append(x, 5.0))))
    assert lh == pytest.approx(lf, rel=1e-6)
    assert float(held.loss(held.to_u(np.append(x, 8.0)))) != pytest.approx(lf, rel=1e-3)


def test_oversampled_basis_is_the_oversampled_simulator():
    """oversample = 2: the basis simulator integrates on the finer grid and low-passes."""
    p = CalibrationProblem(_table(), CalibrationConfig(**BASE, oversample=2))
    assert p.basis.sim.oversample == 2 and p.basis.sim.n_out == 400


@pytest.mark.parametrize("kw, match", [
    ({"geometry": {"teeth_pinion": 20}}, "geometry: 'teeth_pinion' is not one of"),
    ({"geometry": {"module_mm": 80.0}}, r"geometry\[module_mm\]"),
    ({"hold_torques": ("5Nm",)}, "hold_torques: label '5Nm' has no torque"),
    ({"oversample": 0}, "oversample"),
])
def test_bad_config(kw, match):
    with pytest.raises(ValueError, match=match):
        CalibrationConfig(**{**BASE, **kw}).check()


def test_every_label_held_is_refused():
    cfg = CalibrationConfig(**{**BASE, "free": BASE["free"] + ("torque",)}, torques={"20Nm": 20.0, "5Nm": 5.0},
                            hold_torques=("20Nm", "5Nm"))
    with pytest.raises(ValueError, match="every label is held"):
        CalibrationProblem(_table(), cfg)


def test_geometry_applies_to_every_stage():
    from gearjax.calibrate.config import train_for

    t = train_for("phm09_helical", None, {"module_mm": 2.5, "helix_angle_deg": 25.0})
    assert [(st.geometry.module_mm, st.geometry.helix_angle_deg) for st in t.stages] == [(2.5, 25.0), (2.5, 25.0)]
    assert [(st.geometry.teeth_pinion, st.geometry.teeth_gear) for st in t.stages] == [(16, 48), (24, 40)]
    assert t.rig == gearjax.get_train("phm09_helical").rig


def test_phm09_measured_table_names_sidebands_by_order():
    from pathlib import Path

    from gearjax.data.phm09 import measured_table

    raw = pd.read_csv(Path(gearjax.__file__).parent / "data" / "phm09_measured.csv", comment="#")
    t = measured_table()
    for k, side, name in ((8, "m1", "amp_o7"), (8, "p1", "amp_o9"), (16, "m1", "amp_o15"), (16, "p1", "amp_o17")):
        np.testing.assert_array_equal(t[name].to_numpy(), raw[f"amp_o{k}_{side}"].to_numpy())
    np.testing.assert_array_equal(t["amp_o16"].to_numpy(), raw["amp_o16"].to_numpy())


def test_per_stage_geometry_keys():
    from gearjax.calibrate.config import train_for

    t = train_for("phm09_helical", None, {"helix_angle_deg": 15.0, "face_width_mm@1": 30.0})
    assert [(st.geometry.helix_angle_deg, st.geometry.face_width_mm) for st in t.stages] == [(15.0, 20.0),
                                                                                             (15.0, 30.0)]
    with pytest.raises(ValueError, match=r"'face_width_mm@2' names a stage outside \[0, 1\]"):
        train_for("phm09_helical", None, {"face_width_mm@2": 30.0})
    with pytest.raises(ValueError, match="geometry: 'face_width_mm@x' is not one of"):
        train_for("phm09_helical", None, {"face_width_mm@x": 30.0})


def test_per_order_weights():
    """Orders (17, 34) weighted (0, w): order 17 is reported, not fitted, and the loss is
    that of order 34 alone with weight w / 2 (the mean runs over both orders' targets)."""
    t = _table()
    t["amp_o17"], t["amp_o34"] = 0.02, 0.005
    both = CalibrationProblem(t, CalibrationConfig(**BASE, orders=(17.0, 34.0), order_weight=(0.0, 0.4)))
    one = CalibrationProblem(t, CalibrationConfig(**BASE, orders=(34.0,), order_weight=0.2))
    u = both.to_u(np.array([0.04, 1.2, 1.5]))
    assert float(both.loss(u)) == pytest.approx(float(one.loss(u)), rel=1e-6)
    rms_only = CalibrationProblem(t, CalibrationConfig(**BASE))
    assert float(both.loss(u)) > float(rms_only.loss(u)) * (1 + 1e-3)
    with pytest.raises(ValueError, match="order_weight has 3 entries"):
        CalibrationConfig(**BASE, orders=(17.0, 34.0), order_weight=(0.0, 0.4, 1.0)).check()


def test_gradients_of_torque_noise_and_damping_groups_match_finite_differences():
    """Issue 17 item 1 for the calibration's own parameter classes: d loss / du by AD
    (the loss's gradient chained with the VJP of the basis solves) equals Richardson
    central differences to 1e-4 for two damping groups, the error scale, the gain, a
    label's torque (the other label held), the noise floor, with an order target."""
    from _fd import richardson

    t = _table(rms=0.05)
    t["amp_o17"] = 0.01
    cfg = CalibrationConfig(**{**BASE, "free": ("damping", "error_scale", "gain", "torque", "noise")},
                            damping_groups=2, torques={"20Nm": 20.0, "5Nm": 7.0}, hold_torques=("20Nm",),
                            orders=(17.0,), order_weight=0.5, start={"noise": 0.02})
    prob = CalibrationProblem(t, cfg)
    assert prob.names == ("damping_0", "damping_1", "error_scale", "gain_vertical", "torque_5Nm", "noise_vertical")
    u = prob.u0 + 0.1
    _, g = prob.value_and_grad(u)
    for i, name in enumerate(prob.names):
        fd = richardson(lambda s: float(prob.loss(u.at[i].add(s))), 1e-2)
        assert abs(float(g[i]) - fd) <= 1e-4 * abs(fd), (name, float(g[i]), fd)
