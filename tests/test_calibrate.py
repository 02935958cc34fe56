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
from gearjax.calibrate import (CalibrationConfig, CalibrationProblem, calibrate, calibrated_model, load_measured,
                               predict_rms)
from gearjax.cli.app import main

FIT = Path(__file__).resolve().parents[1] / "gearjax" / "data" / "phm09_fit.json"
SPEEDS, LOADS, CH = (20.0, 30.0, 40.0), (5.0, 20.0), ("vertical", "horizontal")
BASE = dict(preset="bgu_spur_17_38", channels=CH, fs_hz=20_000.0, duration_s=0.02, settle_s=0.02, draws=2,
            progress=False)
# the same numerics as flags of `gearjax calibrate` (shares the compiled basis with BASE)
CLI_BASE = ["--preset", "bgu_spur_17_38", "--channels", ",".join(CH), "--fs", "20000", "--duration", "0.02",
            "--settle", "0.02", "--draws", "2", "--method", "profile"]
TRUTH = {"damping": 0.03, "error_scale": 1.3, "gain": 2.0}


def _table(rms=1.0):
    return pd.DataFrame([dict(speed_rps=s, load_nm=L, channel=c, rms_g=rms) for s in SPEEDS for L in LOADS for c in CH])


def _power_rms(channels: dict) -> dict:
    """sqrt(mean over draws of the mean-removed power): the fit's RMS definition."""
    return {k: math.sqrt(float(np.mean(np.var(v, axis=-1)))) for k, v in channels.items()}


@pytest.fixture(scope="module")
def synthetic():
    """(problem at the fit start, synthetic measured table from the model at TRUTH)."""
    cfg = CalibrationConfig(**BASE, free=("damping", "error_scale", "gain"), method="profile",
                            start={"damping": 0.06, "error_scale": 1.0, "gain": 1.0})
    prob = CalibrationProblem(_table(), cfg)
    x = np.array([TRUTH["damping"], TRUTH["error_scale"], TRUTH["gain"], TRUTH["gain"]])
    r = np.asarray(prob.residuals(prob.to_u(x)))      # log model - log 1
    rows, k = [], 0
    for _, p in prob.points.iterrows():
        for c in prob.channels:
            rows.append(dict(speed_rps=p.speed_rps, load_label=p.load_label, channel=c, rms_g=math.exp(r[k])))
            k += 1
    meas = pd.DataFrame(rows)
    meas["load_nm"] = [float(s[:-2]) for s in meas["load_label"]]
    return prob.with_measured(meas), meas


@pytest.fixture(scope="module")
def phm09_fit():
    fit = json.loads(FIT.read_text())
    pts = {p["channel"]: p for p in fit["points"] if p["speed_rps"] == 40.0 and p["load_label"] == "High"}
    return fit, pts


def test_gradients_match_finite_differences(synthetic):
    prob, _ = synthetic
    u = jnp.asarray(prob.u0)
    _, g = prob.value_and_grad(u)
    h = 1e-2          # the loss has a ~1e-10 relative noise floor; Richardson-extrapolated central FD
    for i, name in enumerate(prob.names):
        d = lambda hh: (float(prob.loss(u.at[i].add(hh))) - float(prob.loss(u.at[i].add(-hh)))) / (2 * hh)
        fd = (4 * d(h / 2) - d(h)) / 3
        assert abs(float(g[i]) - fd) <= 1e-4 * abs(fd), (name, float(g[i]), fd)


def test_synthetic_recovery(synthetic):
    prob, meas = synthetic
    res = calibrate(meas, problem=prob)
    v = res.values
    assert abs(v["damping"] / TRUTH["damping"] - 1) < 0.05
    assert abs(v["error_scale"] / TRUTH["error_scale"] - 1) < 0.05
    for c in CH:
        assert abs(v[f"gain_{c}"] / TRUTH["gain"] - 1) < 0.05
    # identifiable from RMS alone on this grid: the Gauss-Newton Hessian (log-parameters)
    # is well conditioned (the known load splits gain from error scale via the load term)
    assert res.hessian_condition < 1e6
    assert res.loss < 1e-8 and res.metrics["max_abs_log_error"] < 1e-4
    assert len(res.loss_history) >= 2 and res.n_solves > 0 and res.wall_s > 0
    d = res.to_dict()
    assert d["gain"]["vertical"] == pytest.approx(v["gain_vertical"])
    model = res.model()
    assert model.gains == {c: pytest.approx(v[f"gain_{c}"]) for c in CH}
    assert float(model.damping[0]) == pytest.approx(v["damping"])
    assert model.spec.scale_f_f == pytest.approx(v["error_scale"])


def test_phm09_fit_predicts_stored_points(phm09_fit):
    """The calibrated model's signals reproduce the fitted RMS stored in the fit JSON.
    Stored: the basis superposition of the fit; here: a direct simulation of the fitted
    model (same draws): they agree to ~2e-9 (round-off of the two routes), so 1e-6."""
    fit, pts = phm09_fit
    model = calibrated_model(FIT)
    assert model.damping_frame == fit["damping_frame"] == "elastic"
    legacy = {k: v for k, v in fit.items() if k != "damping_frame"}
    assert calibrated_model(legacy).damping_frame == "absolute"             # the frame of fits before the key
    assert model.simulator.oversample == fit["oversample"]
    assert [st.geometry.module_mm for st in model.simulator.train.stages] == [fit["geometry"]["module_mm"]] * 2
    assert model.torque_nm_per_label == fit["torque_nm_per_label"] and model.gains == fit["gain"]
    res = model.simulate(40.0, load_label="High", draws=fit["draws"], seed=fit["seed"])
    assert res.load_nm == fit["torque_nm_per_label"]["High"] and set(res.channels) == set(fit["gain"])
    rms = _power_rms(res.channels)
    for ch, p in pts.items():
        assert rms[ch] == pytest.approx(p["fitted_rms_g"], rel=1e-6), ch
        assert abs(math.log(rms[ch] / p["measured_rms_g"])) <= fit["metrics"]["max_abs_log_error"] * (1 + 1e-6)
    # one implementation: predict_rms is the RMS of these signals
    pred = predict_rms(fit, "phm09_helical", 40.0, load_label="High", draws=fit["draws"], seed=fit["seed"])
    assert pred == {ch: pytest.approx(rms[ch], rel=1e-6) for ch in rms}


def test_noise_floor_adds_in_power(phm09_fit):
    """A noise floor n adds n^2 to every draw's power (measured^2 = (g sim)^2 + n^2)."""
    fit, pts = phm09_fit
    noisy = calibrated_model({**fit, "noise_g": {"input": 0.3, "output": 0.0}})
    res = noisy.simulate(40.0, load_label="High", draws=fit["draws"], seed=fit["seed"])
    clean = calibrated_model({**fit, "noise_g": {"input": 0.0, "output": 0.0}}).simulate(
        40.0, load_label="High", draws=fit["draws"], seed=fit["seed"])
    p_noisy, p_clean = np.var(res.channels["input"], -1), np.var(clean.channels["input"], -1)
    np.testing.assert_allclose(p_noisy, p_clean + 0.3 ** 2, rtol=1e-6)
    np.testing.assert_array_equal(res.channels["output"], clean.channels["output"])
    noise = res.channels["input"] - clean.channels["input"]
    assert np.all(np.abs(noise.std(-1) / 0.3 - 1) < 1e-9)
    gear_power = pts["input"]["fitted_rms_g"] ** 2 - fit["noise_g"]["input"] ** 2     # the fit's floor removed
    assert res.meta["predicted_rms_g"]["input"] == pytest.approx(math.sqrt(gear_power + 0.09), rel=1e-6)


def test_cli_simulate_params(tmp_path, capsys, phm09_fit):
    fit, pts = phm09_fit
    out = tmp_path / "x.npz"
    assert main(["simulate", "--params", str(FIT), "--preset", "phm09_helical", "--speed-rps", "40",
                 "--load-label", "High", "--draws", str(fit["draws"]), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["load_nm"] == fit["torque_nm_per_label"]["High"] and summary["out"] == str(out)
    with np.load(out) as z:
        chans = {c: z[c] for c in fit["gain"]}
    assert all(v.shape == (fit["draws"], round(fit["duration_s"] * fit["fs_hz"])) for v in chans.values())
    rms = _power_rms(chans)
    for ch, p in pts.items():
        assert rms[ch] == pytest.approx(p["fitted_rms_g"], rel=1e-6), ch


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
