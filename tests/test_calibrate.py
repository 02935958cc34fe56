"""Calibration: AD vs FD gradients, synthetic recovery, the calibrated model (signals,
noise floor, predict_rms), the shipped PHM09 fit, the CLI (calibrate, simulate --params)
and bad input."""
import json
import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

import gearjax  # noqa: F401
from calib_problem import BASE, CH, CLI_BASE, ORDERS, problem
from calib_problem import table as _table
from gearjax.calibrate import (CalibrationConfig, CalibrationProblem, calibrate, calibrated_model, load_measured,
                               predict_rms)
from gearjax.cli.app import main

FIT = Path(__file__).resolve().parents[1] / "gearjax" / "data" / "phm09_fit.json"
CSV = Path(__file__).resolve().parents[1] / "gearjax" / "data" / "phm09_measured.csv"
TRUTH = {"damping": 0.03, "error_scale": 1.3, "gain": 2.0}


def _power_rms(channels: dict) -> dict:
    """sqrt(mean over draws of the mean-removed power): the fit's RMS definition."""
    return {k: math.sqrt(float(np.mean(np.var(v, axis=-1)))) for k, v in channels.items()}


@pytest.fixture(scope="module")
def synthetic():
    """(problem at the fit start, synthetic measured table from the model at TRUTH).
    The problem is tests/calib_problem.py's, test_calibrate_path's numerics (one set of
    compiled basis programs for both modules); its order amplitudes are carried with weight
    0 (reported, not fitted: this fit is to the RMS alone, as before the orders were added)."""
    prob = problem(("damping", "error_scale", "gain"), start=(("damping", 0.06), ("error_scale", 1.0), ("gain", 1.0)),
                   order_weight=0.0)
    x = np.array([TRUTH["damping"], TRUTH["error_scale"], TRUTH["gain"], TRUTH["gain"]])
    u = prob.to_u(x)
    lr, la = (np.asarray(a) for a in prob.objective.predictions(u, prob.gram(u)))
    rows = []
    for i, p in prob.points.iterrows():
        for c, ch in enumerate(prob.channels):
            rows.append(dict(speed_rps=p.speed_rps, load_label=p.load_label, channel=ch, rms_g=math.exp(lr[i, c]),
                             **{f"amp_o{k:g}": math.exp(la[i, c, o]) for o, k in enumerate(ORDERS)}))
    meas = pd.DataFrame(rows)
    meas["load_nm"] = [float(s[:-2]) for s in meas["load_label"]]
    return prob.with_measured(meas), meas


@pytest.fixture(scope="module")
def phm09_fit():
    return json.loads(FIT.read_text())


PHM09_POINTS = tuple((s, lab) for s in (30.0, 40.0, 50.0) for lab in ("High", "Low"))


@pytest.fixture(scope="module")
def phm09_sims(phm09_fit):
    """The shipped fit's calibrated model and its simulations at the fit's 6 operating
    points (3 speeds x 2 load labels; both channels: 12 RMS points) with the fit's draws
    and seed: one compiled program (speed and torque are traced operands). The record is the
    fit's (0.1 s after 0.04 s at 40 kHz): the RMS it claims is that record's."""
    fit = phm09_fit
    model = calibrated_model(FIT)
    return model, {pt: model.simulate(pt[0], load_label=pt[1], draws=fit["draws"], seed=fit["seed"])
                   for pt in PHM09_POINTS}


def _phm09_measured_rms() -> dict:
    """(speed, label, channel) -> measured RMS [g]: the geometric mean of the two repeats in
    gearjax/data/phm09_measured.csv (what `load_measured` makes the fit's targets), the
    table tests/test_phm09.py re-derives from the raw records."""
    t = pd.read_csv(CSV, comment="#")
    g = t.groupby(["nominal_speed_hz", "load_label", "channel"])["rms_g"]
    return {k: math.exp(float(np.mean(np.log(v)))) for k, v in g}


def test_gradients_match_finite_differences(synthetic):
    prob, _ = synthetic
    u = jnp.asarray(prob.u0)
    _, g = prob.value_and_grad(u)
    # the basis statistics depend on the damping alone: one solve serves the other entries' FD
    st0 = prob.gram(u)
    di = prob.params.index("damping")
    h = 1e-2          # the loss has a ~1e-10 relative noise floor; Richardson-extrapolated central FD
    for i, name in enumerate(prob.names):
        f = prob.loss if i in di else (lambda uu: prob.objective.loss(uu, st0))  # noqa: E731
        d = lambda hh: (float(f(u.at[i].add(hh))) - float(f(u.at[i].add(-hh)))) / (2 * hh)  # noqa: E731
        fd = (4 * d(h / 2) - d(h)) / 3
        assert abs(float(g[i]) - fd) <= 1e-4 * abs(fd), (name, float(g[i]), fd)


def test_synthetic_recovery(synthetic):
    """RMS made by the model at TRUTH (damping 0.03, error scale 1.3, gains 2), fitted from
    damping 0.06, error scale 1, gains 1 (method "profile"): the fit ends at the truth.
    Achieved (6 damping iterations, loss 1.3e-15): damping -3.3e-6, error scale -2.3e-6,
    gains +6.6e-7 relative; asserted 7e-6 for each (2x the largest: the four come from the
    one point where the damping descent stops, its gradient test 1e-7). Its fitted RMS are
    within 5.6e-8 in log (asserted 1e-6: the floor for round-off across CPUs)."""
    prob, meas = synthetic
    res = calibrate(meas, problem=prob)
    v = res.values
    assert abs(v["damping"] / TRUTH["damping"] - 1) < 7e-6, v["damping"]
    assert abs(v["error_scale"] / TRUTH["error_scale"] - 1) < 7e-6, v["error_scale"]
    for c in CH:
        assert abs(v[f"gain_{c}"] / TRUTH["gain"] - 1) < 7e-6, (c, v[f"gain_{c}"])
    # identifiable from RMS alone on this grid: the Gauss-Newton Hessian (log-parameters)
    # is well conditioned (the known load splits gain from error scale via the load term);
    # achieved 1.83e4, asserted 4e4 (2.2x)
    assert res.hessian_condition < 4e4, res.hessian_condition
    # loss = mean squared log residual: 1e-12 is the 1e-6 floor per residual (achieved 1.3e-15)
    assert res.loss < 1e-12 and res.metrics["max_abs_log_error"] < 1e-6, (res.loss, res.metrics)
    assert len(res.loss_history) >= 2 and res.n_solves > 0 and res.wall_s > 0
    d = res.to_dict()
    assert d["gain"]["vertical"] == pytest.approx(v["gain_vertical"])
    model = calibrated_model(res)
    assert model.gains == {c: pytest.approx(v[f"gain_{c}"]) for c in CH}
    assert float(model.damping[0]) == pytest.approx(v["damping"])
    assert model.spec.scale_f_f == pytest.approx(v["error_scale"])


def test_phm09_fit_reproduces_the_measured_rms(phm09_fit, phm09_sims):
    """The shipped fit's model simulated now (`calibrated_model`: the preset at the fitted
    geometry, damping, error scales and torques, then the path, gains and noise floors)
    against the measured PHM09 RMS (not the fit's stored predictions) at all 12 points,
    within what the fit claims: its metrics.max_abs_log_error 0.0581 (README: "RMS within
    5.6 % at all 12 points"; 1 - exp(-0.0581) = 5.65 %) and its heavy/light RMS ratios
    within max |rel_error| 0.0863 of load_ratios (README: 8.6 %), each + 1e-6 for round-off
    across CPUs. Achieved: |log error| 4.1e-5 to 0.0581 (30 Hz Low output, the fit's worst
    point, at the bound: the direct simulation equals the fit's basis superposition to
    ~2e-9), ratios 0.14-8.63 %. A change of the model or of the shipped fit that moves the
    worst point out by more than 1e-6 fails here: the fit's and the README's figures are
    then stale (refit with studies/calibrate_phm09.py)."""
    fit = phm09_fit
    model, sims = phm09_sims
    assert model.damping_frame == fit["damping_frame"] == "elastic"
    legacy = {k: v for k, v in fit.items() if k != "damping_frame"}
    assert calibrated_model(legacy).damping_frame == "absolute"             # the frame of fits before the key
    assert model.simulator.oversample == fit["oversample"]
    assert [st.geometry.module_mm for st in model.simulator.train.stages] == [fit["geometry"]["module_mm"]] * 2
    assert model.torque_nm_per_label == fit["torque_nm_per_label"] and model.gains == fit["gain"]
    meas = _phm09_measured_rms()
    assert len(meas) == 12
    # the fit was made against this table: its stored targets are these means
    for p in fit["points"]:
        assert p["measured_rms_g"] == pytest.approx(meas[(p["speed_rps"], p["load_label"], p["channel"])], rel=1e-6)
    rms = {}
    for (s, lab), res in sims.items():
        assert res.load_nm == fit["torque_nm_per_label"][lab] and set(res.channels) == set(fit["gain"])
        for ch, r in _power_rms(res.channels).items():
            rms[(s, lab, ch)] = r
    assert set(rms) == set(meas)
    err = {k: math.log(rms[k] / meas[k]) for k in meas}
    worst = max(err, key=lambda k: abs(err[k]))
    assert abs(err[worst]) <= fit["metrics"]["max_abs_log_error"] + 1e-6, (worst, err[worst])
    ratio_claim = max(abs(r["rel_error"]) for r in fit["load_ratios"])
    for s in (30.0, 40.0, 50.0):
        for ch in fit["gain"]:
            sim_ratio = rms[(s, "Low", ch)] / rms[(s, "High", ch)]       # 'Low' is the heavy label
            meas_ratio = meas[(s, "Low", ch)] / meas[(s, "High", ch)]
            assert abs(sim_ratio / meas_ratio - 1) <= ratio_claim + 1e-6, (s, ch, sim_ratio, meas_ratio)
    # one implementation: predict_rms is the RMS of these signals
    pred = predict_rms(fit, "phm09_helical", 40.0, load_label="High", draws=fit["draws"], seed=fit["seed"])
    assert pred == {ch: pytest.approx(rms[(40.0, "High", ch)], rel=1e-6) for ch in fit["gain"]}


def test_noise_floor_adds_in_power(phm09_fit, phm09_sims):
    """A noise floor n adds n^2 to every draw's power (measured^2 = (g sim)^2 + n^2): a
    floor of 0.3 g against none, and the shipped fit's own floor (0.166 g on the input)."""
    fit = phm09_fit
    noisy = calibrated_model({**fit, "noise_g": {"input": 0.3, "output": 0.0}})
    res = noisy.simulate(40.0, load_label="High", draws=fit["draws"], seed=fit["seed"])
    clean = calibrated_model({**fit, "noise_g": {"input": 0.0, "output": 0.0}}).simulate(
        40.0, load_label="High", draws=fit["draws"], seed=fit["seed"])
    p_noisy, p_clean = np.var(res.channels["input"], -1), np.var(clean.channels["input"], -1)
    np.testing.assert_allclose(p_noisy, p_clean + 0.3 ** 2, rtol=1e-6)
    np.testing.assert_array_equal(res.channels["output"], clean.channels["output"])
    noise = res.channels["input"] - clean.channels["input"]
    assert np.all(np.abs(noise.std(-1) / 0.3 - 1) < 1e-9)
    gear_power = clean.meta["predicted_rms_g"]["input"] ** 2                 # no floor: the gear signal's
    assert res.meta["predicted_rms_g"]["input"] == pytest.approx(math.sqrt(gear_power + 0.09), rel=1e-6)
    shipped = phm09_sims[1][(40.0, "High")].meta["predicted_rms_g"]
    for ch in ("input", "output"):
        clean_power = clean.meta["predicted_rms_g"][ch] ** 2
        assert shipped[ch] == pytest.approx(math.sqrt(clean_power + fit["noise_g"][ch] ** 2), rel=1e-6), ch


def test_cli_simulate_params(tmp_path, capsys, phm09_fit, phm09_sims):
    """`gearjax simulate --params` writes and prints what the API gives for the same inputs
    (same program, same machine: equal to 1e-9; achieved 0)."""
    fit = phm09_fit
    api = phm09_sims[1][(40.0, "High")]
    out = tmp_path / "x.npz"
    assert main(["simulate", "--params", str(FIT), "--preset", "phm09_helical", "--speed-rps", "40",
                 "--load-label", "High", "--draws", str(fit["draws"]), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["load_nm"] == fit["torque_nm_per_label"]["High"] and summary["out"] == str(out)
    with np.load(out) as z:
        chans = {c: z[c] for c in fit["gain"]}
    assert all(v.shape == (fit["draws"], round(fit["duration_s"] * fit["fs_hz"])) for v in chans.values())
    for ch in fit["gain"]:
        np.testing.assert_allclose(chans[ch], api.channels[ch], rtol=1e-9, atol=1e-9 * np.abs(api.channels[ch]).max())
    assert summary["rms_g"] == {ch: pytest.approx(v, rel=1e-9) for ch, v in api.rms().items()}
    pred = api.meta["predicted_rms_g"]
    assert summary["predicted_rms_g"] == {ch: pytest.approx(v, rel=1e-9) for ch, v in pred.items()}


def test_cli_calibrate_writes_a_loadable_fit(tmp_path, capsys, synthetic):
    _, meas = synthetic
    table, out = tmp_path / "m.csv", tmp_path / "fit.json"
    meas.to_csv(table, index=False)
    assert main(["calibrate", "--measured", str(table), *CLI_BASE, "--max-iter", "3", "--out", str(out),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    fit = json.loads(out.read_text())
    assert summary["values"] == fit["values"] and fit["loss"] < fit["loss_history"][0]
    assert fit["damping_frame"] == "absolute"                                   # the bgu_spur_17_38 rig's
    model = calibrated_model(out)
    assert model.gains == fit["gain"] and model.preset == "bgu_spur_17_38"
    assert sorted(model.torque_nm_per_label) == ["20Nm", "5Nm"]
    with pytest.raises(ValueError, match="preset"):
        calibrated_model(out, "khk")


def test_bad_input(tmp_path):
    t = _table()
    with pytest.raises(ValueError, match="rms_g"):
        load_measured(t.drop(columns=["rms_g"]))
    with pytest.raises(ValueError, match="speed"):
        load_measured(t.drop(columns=["speed_rps"]))
    with pytest.raises(ValueError, match="load"):
        load_measured(t.drop(columns=["load_nm"]))
    bad = t.copy()
    bad.loc[3, "rms_g"] = 0.0
    with pytest.raises(ValueError, match=r"rms_g = 0.0 \(row 3\) is outside its valid range \(0, inf\)"):
        load_measured(bad)
    with pytest.raises(ValueError, match="stiffness"):
        CalibrationProblem(t, CalibrationConfig(**{**BASE, "free": ("damping", "stiffness")}))
    with pytest.raises(ValueError, match="start of damping"):
        CalibrationProblem(t, CalibrationConfig(**{**BASE, "free": ("damping",), "bounds": {"damping": (0.1, 0.2)}}))
    with pytest.raises(ValueError, match="method"):
        CalibrationConfig(method="newton").check()
    with pytest.raises(FileNotFoundError):
        load_measured(tmp_path / "absent.csv")
    fit = json.loads(FIT.read_text())
    model = calibrated_model(fit)
    with pytest.raises(ValueError, match="preset"):
        calibrated_model(fit, "khk")
    with pytest.raises(ValueError, match="load_label = 'Bogus' is not one of: High, Low"):
        model.simulate(40.0, load_label="Bogus")
    for kw in ({}, {"load_nm": 5.0, "load_label": "High"}):
        with pytest.raises(ValueError, match="load_nm / load_label"):
            model.simulate(40.0, **kw)
    with pytest.raises(ValueError, match="load_nm"):
        model.simulate(40.0, load_nm=-1.0)
    with pytest.raises(ValueError, match="speed_rps"):
        model.simulate(0.0, load_label="High")
    with pytest.raises(ValueError, match="missing key 'gain'"):
        calibrated_model({k: v for k, v in fit.items() if k != "gain"})


def _err(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_cli_bad_input_exit_2(tmp_path, capsys):
    p = tmp_path / "m.csv"
    _table().drop(columns=["channel"]).to_csv(p, index=False)
    args = ["calibrate", "--measured", str(p), "--preset", "bgu_spur_17_38"]
    assert main([*args, "--out", str(tmp_path / "f.json")]) == 2
    assert "channel" in _err(capsys)
    _table().to_csv(p, index=False)
    assert main([*args, "--free", "damping,bogus", "--out", str(tmp_path / "f.json")]) == 2
    assert "bogus" in _err(capsys)
    assert main([*args, "--out", str(tmp_path / "absent" / "f.json")]) == 2       # checked before fitting
    assert "--out" in _err(capsys) and not (tmp_path / "absent").exists()
    assert main([*args, "--out", str(tmp_path / "f.json"), "--plot", str(tmp_path)]) == 2
    assert "--plot" in _err(capsys) and not (tmp_path / "f.json").exists()
    assert main([*args, "--geometry", "module_mm", "--out", str(tmp_path / "f.json")]) == 2
    assert "--geometry 'module_mm' must be FIELD=VALUE" in _err(capsys)
    assert main([*args, "--geometry", "teeth_gear=30", "--out", str(tmp_path / "f.json")]) == 2
    assert "geometry: 'teeth_gear' is not one of" in _err(capsys)
    assert main([*args, "--hold-torque", "5Nm", "--out", str(tmp_path / "f.json")]) == 2
    assert "hold_torques: label '5Nm' has no torque" in _err(capsys) and not (tmp_path / "f.json").exists()
    sim = ["simulate", "--params", str(FIT), "--preset", "phm09_helical", "--speed-rps", "40"]
    assert main([*sim, "--load-label", "Bogus"]) == 2
    assert "load_label = 'Bogus'" in _err(capsys)
    assert main([*sim, "--load-label", "High", "--grade", "5"]) == 2
    assert "--grade" in _err(capsys)
    assert main(["simulate", "--params", str(tmp_path / "none.json"), "--load-label", "High"]) == 2
    assert "--params" in _err(capsys)
