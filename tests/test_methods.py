"""The methods as values (`gearjax.dynamics.methods`, issue 38 item 1): the support table,
a test per cell, and the entry points (Simulator, CLI, dataset spec) running each method.

Each supported cell names the tests that check it (comparing the two methods where both
support the feature, else against a closed form or the group's reference); the check
below makes sure those tests exist, so the table cannot point at nothing. Each refused
cell is triggered here and must raise a ValueError naming the feature, before any work
(the assembly is patched to fail if it is reached)."""
from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

import gearjax as gj
from gearjax.cli import main
from gearjax.datasets.spec import DatasetSpec
from gearjax.dynamics import methods as M
from gearjax.dynamics import simulate as S
from gearjax.dynamics.modal import ModalSolver

HERE = Path(__file__).parent

#: per (feature, method) that is supported: the tests that check it
CHECKED_BY = {
    ("float64", "etdrk4"): ["test_dynamics.py::test_bgu_ideal_against_reference"],
    ("float64", "modal"): ["test_modal.py::test_against_reference_khk_state_phase",
                           "test_methods.py::test_simulate_with_both_methods"],
    ("float32", "modal"): ["test_modal.py::test_float32_path"],
    ("reverse_mode", "etdrk4"): ["test_dynamics.py::test_gradients_match_finite_differences"],
    ("reverse_mode", "modal"): ["test_modal.py::test_gradients_match_finite_differences"],
    ("forward_mode", "etdrk4"): ["test_calibrate_path.py::test_path_gradients_match_finite_differences"],
    ("profile_errors", "etdrk4"): ["test_replay.py::test_replay_error_force_equals_the_reference"],
    ("profile_errors", "modal"): ["test_modal.py::test_against_reference_khk_state_phase",
                                  "test_dataset_axes.py::test_lane_modulation_equals_modulated_excitations"],
    ("fixed_faults", "etdrk4"): ["test_faults.py::test_faulty_vibration_against_reference"],
    ("fixed_faults", "modal"): ["test_modal.py::test_faulted_tables_over_several_mesh_periods"],
    ("random_fault_sizes", "modal"): ["test_modal.py::test_batched_gms_tables",
                                      "test_dataset_axes.py::test_optional_axes_store_reproducible_chunk_invariant_and_labelled"],
    ("per_draw_systems", "etdrk4"): ["test_dataset_profiles.py::test_profile_and_rig_axes_equal_the_simulator_of_each_sample"],
    ("per_draw_systems", "modal"): ["test_dataset_rig_geometry.py::test_random_geometry_samples_equal_their_own_modal_solver"],
    ("two_stage", "etdrk4"): ["test_dynamics.py::test_two_stage_mesh_orders_exact"],
    ("two_stage", "modal"): ["test_methods.py::test_simulate_with_both_methods"],
    ("crowning", "etdrk4"): ["test_crowning.py::test_crowned_dynamics_carry_the_load"],
    ("crowning", "modal"): ["test_methods.py::test_simulate_with_both_methods"],
    ("oversample", "etdrk4"): ["test_antialias.py::test_equals_the_fine_grid_simulation_filtered"],
    ("oversample", "modal"): ["test_antialias.py::test_modal_solver_agrees"],
    ("speed_channels", "etdrk4"): ["test_dynamics.py::test_static_load_balance"],
    ("speed_channels", "modal"): ["test_modal.py::test_against_reference_khk_state_phase"],
    ("speed_profile", "etdrk4"): ["test_speed.py::test_constant_profile_equals_the_scalar_path",
                                  "test_speed.py::test_periodic_load_appears_quasi_statically_in_the_mesh_force"],
    ("contact_loss", "etdrk4"): ["test_dynamics.py::test_contact_loss_clips_separating_teeth"],
    ("moving_load_centre", "etdrk4"): ["test_load_centre.py::test_healthy_helical_tilt_response_and_band_fault"],
    ("through_face_bgu", "etdrk4"): ["test_faults.py::test_faulty_vibration_against_reference"],
    ("tach_channels", "etdrk4"): ["test_speed.py::test_runup_order_tracked_with_the_simulated_tach"],
}


def _test_names(file: str) -> set:
    tree = ast.parse((HERE / file).read_text())
    return {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}


def test_every_supported_cell_names_existing_tests_and_every_cell_is_covered():
    cells = {(f, m) for f, _, by in M.support_table() for m, r in by.items() if not r}
    assert cells == set(CHECKED_BY), (cells ^ set(CHECKED_BY))
    for cell, tests in CHECKED_BY.items():
        for t in tests:
            file, name = t.split("::")
            assert name in _test_names(file), (cell, t)


@pytest.fixture
def no_work(monkeypatch):
    """The assembly fails if reached: a refusal must come first."""
    def fail(*a, **k):
        raise AssertionError("work started before the refusal")
    monkeypatch.setattr(S, "assemble", fail)


def _refusal(feature, method):
    """A call asking `method` for `feature` (the table's refused cells)."""
    train = gj.get_train("khk")
    meth = M.method_named(method)
    sim = lambda **kw: gj.Simulator(train, fs_hz=20_000.0, duration_s=0.01, method=meth, **kw)   # noqa: E731
    if feature == "float32":
        return lambda: DatasetSpec(presets=("khk",), speeds_rps=(30.0,), loads_nm=(10.0,), grades=(5,),
                                               draws=1, duration_s=0.01, fs_hz=20_000.0, method=method,
                                               precision="float32")
    if feature == "random_fault_sizes":
        return lambda: DatasetSpec.from_toml(
            f'presets = ["bgu_spur_17_38"]\nspeeds_rps = [30.0]\nloads_nm = [10.0]\ngrades = [5]\ndraws = 1\n'
            f'duration_s = 0.01\nfs_hz = 20000.0\nmethod = "{method}"\n'
            f'faults = [{{type = "missing", wheel = "gear", tooth = 0}}, {{type = "crack", wheel = "gear", '
            f'tooth = 3, depth_mm = {{dist = "uniform", low = 1.0, high = 2.0}}, angle_deg = 45.0}}]')
    if feature == "forward_mode":
        import diffrax

        return lambda: gj.Simulator(train, fs_hz=20_000.0, duration_s=0.01, adjoint=diffrax.ForwardMode(),
                                    method=meth)
    if feature == "contact_loss":
        return lambda: sim(contact_loss=True)
    if feature == "moving_load_centre":
        return lambda: sim(load_centre="moving")
    if feature == "through_face_bgu":
        return lambda: gj.Simulator(gj.get_train("bgu_spur_17_38"), fs_hz=20_000.0, duration_s=0.01, method=meth,
                                    faults=["through:start=0.2,end=0.8,depth_coef=0.5,contact=bgu"])
    if feature == "tach_channels":
        return lambda: sim(channels=("vertical", "tach"))
    raise KeyError(feature)


# speed_profile is refused by a built Simulator's host checks: test_profiles_refused_before_the_solve
REFUSED = [(f, m) for f, _, by in M.support_table() for m, r in by.items() if r and f != "speed_profile"]


@pytest.mark.parametrize("feature, method", REFUSED, ids=[f"{m}-{f}" for f, m in REFUSED])
def test_refused_cells_raise_naming_the_feature_before_any_work(feature, method, no_work):
    call = _refusal(feature, method)
    with pytest.raises(ValueError, match=f"is not supported by method '{method}'") as e:
        call()
    assert M.SUPPORT[method][feature] in str(e.value)


def test_profiles_refused_before_the_solve(monkeypatch):
    """Speed and load profiles under the modal method: refused by name by the Simulator's
    host checks, before its solver is called (the solver patched to fail)."""
    sim = gj.Simulator(gj.get_train("khk"), fs_hz=20_000.0, duration_s=0.01, settle_s=0.0, method=gj.Modal())
    monkeypatch.setattr(ModalSolver, "run_batch", lambda *a, **k: (_ for _ in ()).throw(AssertionError("solved")))
    for speed, load in ((gj.RampSpeed(10.0, 20.0, 0.0, 0.01), 10.0), (20.0, gj.PeriodicLoad(10.0, 1.0, 50.0))):
        with pytest.raises(ValueError, match="is not supported by method 'modal'.*speed profiles"):
            sim.simulate(speed, load)
        with pytest.raises(ValueError, match="is not supported by method 'modal'"):
            sim.run_batch([speed, speed] if not isinstance(speed, float) else np.full(2, speed), load, None)


def test_method_values_validate_and_the_simulator_takes_one():
    with pytest.raises(ValueError, match="max_step_us = 0.001 is outside"):
        gj.ETDRK4(max_step_us=0.001)
    with pytest.raises(ValueError, match="dtype = 'float16' is not one of"):
        gj.Modal(dtype="float16")
    with pytest.raises(ValueError, match="max_step_us / adjoint are ETDRK4's options"):
        gj.Simulator(gj.get_train("khk"), fs_hz=20_000.0, duration_s=0.01, max_step_us=5.0, method=gj.Modal())
    with pytest.raises(ValueError, match="method must be a method value"):
        gj.Simulator(gj.get_train("khk"), fs_hz=20_000.0, duration_s=0.01, method="modal")
    with pytest.raises(ValueError, match="method = 'rk45' is not one of"):
        M.method_named("rk45")


def _cli(args, capsys) -> dict:
    import json

    assert main(args + ["--json"]) == 0
    return json.loads(capsys.readouterr().out)


# Both methods through `gearjax simulate --method` on a two-stage train (phm09_helical) and
# a crowned khk pair: the modal method's documented accuracy against ETDRK4 is 0.5 % RMS
# (docs/performance.md, issue 14's criterion; measured here: see the note in the assert).
# 0.04 s kept after the default settle (7 time constants of the lowest mode) is 4 input
# revolutions at 100 rps ... enough periods of every mesh for an RMS of the steady response.
@pytest.mark.parametrize("preset, extra", [("phm09_helical", []), ("khk", ["--crowning-um", "5"])],
                         ids=["two_stage", "crowned"])
def test_simulate_with_both_methods(preset, extra, capsys):
    base = ["simulate", "--preset", preset, "--speed-rps", "40", "--load-nm", "20", "--grade", "6",
            "--duration-s", "0.04", "--fs", "20000", "--draws", "2"] + extra
    e = _cli(base + ["--method", "etdrk4"], capsys)
    m = _cli(base + ["--method", "modal"], capsys)
    assert m["method"] == "modal" and e["method"] == "etdrk4"
    for ch, v in e["rms_g"].items():
        assert m["rms_g"][ch] == pytest.approx(v, rel=0.005), (ch, m["rms_g"][ch], v)


def test_simulate_refuses_a_modal_profile_in_one_line(capsys):
    assert main(["simulate", "--preset", "khk", "--method", "modal", "--speed-profile", "ramp:10:20"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--speed-profile is not supported by method 'modal'" in err[0]
    assert main(["simulate", "--preset", "khk", "--method", "rk45"]) == 2
    assert "--method = 'rk45' is not one of" in capsys.readouterr().err


def test_info_methods_prints_the_table(capsys):
    out = _cli(["info", "--methods"], capsys)
    rows = {r["feature"]: r for r in out["features"]}
    assert set(rows) == set(M.FEATURES) and out["methods"] == ["etdrk4", "modal"]
    assert rows["contact_loss"]["support"] == {"etdrk4": True, "modal": False}
    assert rows["float32"]["refusal"]["etdrk4"] == M.SUPPORT["etdrk4"]["float32"]


def test_calibration_with_both_methods():
    """The calibration's basis solved by each method (`CalibrationConfig.solution_method`),
    on tests/calib_problem.py's spur problem (0.02 s after a 0.02 s settle, 20 kHz, phase
    "nominal"): the modal method against ETDRK4 at 2.5 us. Measured (this code): the
    predicted RMS of the six points within 0.05-0.27 % -> asserted 0.5 % (the modal method's
    documented accuracy); ETDRK4 at its calibration default of 10 us is itself 2.6-3.1 % off
    at 20 rps here (0.3-0.5 % at 30, 40 rps). The order amplitudes (orders 17, 34) at 40 rps:
    0.07-0.25 % -> asserted 1 %; at 20 and 30 rps the 0.02 s record holds 6.8 and 10 periods
    of order 17 and its lines move by 4-34 % between ETDRK4's steps and by 7-66 % between the
    methods: the record's shortness, not the method (docs/performance.md), so not asserted."""
    import dataclasses

    import jax.numpy as jnp
    from calib_problem import BASE, SPEEDS, LOADS, table

    from gearjax.calibrate import CalibrationConfig, CalibrationProblem

    cfg = CalibrationConfig(**BASE, free=("damping", "error_scale", "gain"), method="profile")
    with pytest.raises(ValueError, match="max_step_us = 5 is an option of solution_method 'etdrk4'"):
        dataclasses.replace(cfg, solution_method="modal", max_step_us=5.0).check()
    e = CalibrationProblem(table(), dataclasses.replace(cfg, max_step_us=2.5))
    m = CalibrationProblem(table(), dataclasses.replace(cfg, solution_method="modal"))
    assert m.basis.sim.method.name == "modal" and e.basis.sim.method.name == "etdrk4"
    u = jnp.asarray(e.u0)
    (re, ae), (rm, am) = (p.objective.predictions(u, p.gram(u)) for p in (e, m))     # log RMS, log amplitudes
    d_rms, d_amp = np.expm1(np.asarray(rm - re)), np.expm1(np.asarray(am - ae))
    assert np.max(np.abs(d_rms)) < 0.005, d_rms
    fast = np.asarray([s == max(SPEEDS) for s in SPEEDS for _ in LOADS])
    assert np.max(np.abs(d_amp[fast])) < 0.01, d_amp
