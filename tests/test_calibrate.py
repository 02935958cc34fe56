"""Calibration (issue 7): AD vs FD gradients, synthetic recovery, bad input, PHM09 fit."""
import json
import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

import gearjax  # noqa: F401
from gearjax.calibrate import CalibrationConfig, CalibrationProblem, calibrate, load_measured, predict_rms

FIT = Path(__file__).resolve().parents[1] / "gearjax" / "data" / "phm09_fit.json"
SPEEDS, LOADS, CH = (20.0, 30.0, 40.0), (5.0, 20.0), ("vertical", "horizontal")
BASE = dict(preset="bgu_spur_17_38", channels=CH, fs_hz=20_000.0, duration_s=0.02, settle_s=0.02, draws=2,
            progress=False)
TRUTH = {"damping": 0.03, "error_scale": 1.3, "gain": 2.0}


def _table(rms=1.0):
    return pd.DataFrame([dict(speed_rps=s, load_nm=L, channel=c, rms_g=rms) for s in SPEEDS for L in LOADS for c in CH])


@pytest.fixture(scope="module")
def synthetic():
    """(problem at the fit start, synthetic measured table from the model at TRUTH)."""
    cfg = CalibrationConfig(**BASE, free=("damping", "error_scale", "gain"), method="profile",
                            start={"damping": 0.06, "error_scale": 1.0, "gain": 1.0})
    prob = CalibrationProblem(_table(), cfg)
    x = np.array([TRUTH["damping"], TRUTH["error_scale"], TRUTH["gain"], TRUTH["gain"]])
    r = np.asarray(prob.residuals(jnp.asarray(prob.to_u(x))))      # log model - log 1
    rows, k = [], 0
    for _, p in prob.points.iterrows():
        for c in prob.channels:
            rows.append(dict(speed_rps=p.speed_rps, load_label=p.load_label, channel=c, rms_g=math.exp(r[k])))
            k += 1
    meas = pd.DataFrame(rows)
    meas["load_nm"] = [float(s[:-2]) for s in meas["load_label"]]
    return prob.with_measured(meas), meas


def test_gradients_match_finite_differences(synthetic):
    prob, _ = synthetic
    u = jnp.asarray(prob.u0)
    _, g = prob.value_and_grad(u)
    h = 1e-2          # the loss has a ~1e-10 relative noise floor; Richardson-extrapolated central FD
    for i, name in enumerate(prob.names):
        d = lambda hh: (float(prob._loss_jit(u.at[i].add(hh))) - float(prob._loss_jit(u.at[i].add(-hh)))) / (2 * hh)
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


def _cfg(**kw):
    return CalibrationConfig(**{**BASE, **kw})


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
    with pytest.raises(ValueError, match="rms_g"):
        load_measured(bad)
    with pytest.raises(ValueError, match="stiffness"):
        CalibrationProblem(t, _cfg(free=("damping", "stiffness")))
    with pytest.raises(ValueError, match="start of damping"):
        CalibrationProblem(t, _cfg(free=("damping",), bounds={"damping": (0.1, 0.2)}))
    with pytest.raises(FileNotFoundError):
        load_measured(tmp_path / "absent.csv")


def test_cli_bad_input_exit_2(tmp_path, capsys):
    from gearjax.cli.app import main

    p = tmp_path / "m.csv"
    _table().drop(columns=["channel"]).to_csv(p, index=False)
    assert main(["calibrate", "--measured", str(p), "--preset", "bgu_spur_17_38", "--out", str(tmp_path / "f.json")]) == 2
    assert "channel" in capsys.readouterr().err
    _table().to_csv(p, index=False)
    assert main(["calibrate", "--measured", str(p), "--preset", "bgu_spur_17_38", "--free", "damping,bogus",
                 "--out", str(tmp_path / "f.json")]) == 2
    assert "bogus" in capsys.readouterr().err


def test_phm09_fit_predicts_measured_point():
    if not FIT.is_file():
        pytest.skip("gearjax/data/phm09_fit.json is absent")
    fit = json.loads(FIT.read_text())
    for k in ("gain", "torque_nm_per_label", "damping", "error_scales", "grade", "fs_hz", "duration_s",
              "draws", "seed", "gearjax_version", "metrics"):
        assert k in fit
    pt = next(p for p in fit["points"] if p["speed_rps"] == 40.0 and p["load_label"] == "High")
    pred = predict_rms(fit, "phm09_helical", 40.0, load_label="High", draws=fit["draws"], seed=fit["seed"])
    for p in fit["points"]:
        if p["speed_rps"] == 40.0 and p["load_label"] == "High":
            err = abs(math.log(pred[p["channel"]] / p["measured_rms_g"]))
            assert err <= fit["metrics"]["max_abs_log_error"] + 0.02, (p, pred)
    assert set(pred) == set(fit["gain"]) and pt
