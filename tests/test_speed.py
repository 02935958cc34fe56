"""Speed and load profiles (gearjax.dynamics.speed), the simulated tachometer, and their
use by Simulator and `gearjax simulate`: a run-up order-tracked with the simulated tach
(the must-show), the scalar path reproduced, closed-form angles, the speed channel
following the profile, a load fluctuation's quasi-static mesh force, bad values."""
import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

from gearjax import (ConstantLoad, ConstantSpeed, FluctuatingSpeed, PeriodicLoad, RampSpeed, RandomLoad, Simulator,
                     TableSpeed, get_train)
from gearjax.cli.app import main
from gearjax.dynamics.ode import OdeModel
from gearjax.signals import angular_resample, order_spectrum, tach_edges

RUNUP_FS = 100_000.0         # point samples of the acceleration: its content above 25 kHz must not
RUNUP_SETTLE, RUNUP_T = 0.2, 1.0   # alias, for in a ramp the aliases sweep through the order band


@pytest.fixture(scope="module")
def runup():
    """khk, ideal profile, 10 N m: settled at 10 rps for 0.2 s, then a linear run-up to
    40 rps over the 1 s kept record."""
    sim = Simulator(get_train("khk"), fs_hz=RUNUP_FS, duration_s=RUNUP_T, settle_s=RUNUP_SETTLE,
                    channels=("mesh_force_0", "vertical", "speed_in", "tach", "tach_out"))
    prof = RampSpeed(10.0, 40.0, sim.settle_s, sim.settle_s + RUNUP_T)
    return sim, prof, sim.simulate(prof, 10.0)


def _line_fraction(x, tach, order, window="rect"):
    a = angular_resample(x, RUNUP_FS, tach=tach, pulses_per_rev=1, samples_per_rev=256)
    o, amp = order_spectrum(a.x, 256, window=window)
    e = amp ** 2
    return float(e[np.abs(o - order) <= 0.5].sum() / e[np.abs(o - order) <= 5.0].sum()), a.n_rev


def test_runup_order_tracked_with_the_simulated_tach(runup):
    """MUST SHOW. Run-up 10 -> 40 rps (khk, ideal profile, 10 N m, 20 pinion teeth: the mesh
    sweeps 200 -> 800 Hz), settled 0.2 s at 10 rps, 1 s ramp sampled at 100 kHz. The signal
    is resampled to uniform input-shaft angle with the simulated tach channel
    (`angular_resample`, 1 pulse/rev, 256 samples/rev), and its order spectrum
    (`order_spectrum`, rectangular window over the 24 whole revolutions: 1/24-order bins)
    taken. Line fraction := sum of |A(o)|^2 over |o - 20| <= 0.5 divided by the sum over
    |o - 20| <= 5 orders. Measured: vertical acceleration 0.975, mesh force 0.970 (1.000
    with a Hann window); both asserted >= 0.95. Resampled with the mean speed instead of the
    tach, the line smears (0.067, asserted < 0.1). (Sampled at 50 kHz the vertical gives
    0.878, at 10 kHz 0.10: aliased high-frequency content, docs/speed.md.)"""
    sim, prof, res = runup
    tach = res.channels["tach"][0]
    f_force, n_rev = _line_fraction(res.channels["mesh_force_0"][0], tach, 20)
    f_hann, _ = _line_fraction(res.channels["mesh_force_0"][0], tach, 20, "hann")
    f_vert, _ = _line_fraction(res.channels["vertical"][0], tach, 20)
    a = angular_resample(res.channels["mesh_force_0"][0], RUNUP_FS, speed_rps=res.speed_rps, samples_per_rev=256)
    o, amp = order_spectrum(a.x, 256)
    f_const = float((amp[np.abs(o - 20) <= 0.5] ** 2).sum() / (amp[np.abs(o - 20) <= 5] ** 2).sum())
    print(f"\nrun-up 10->40 rps, khk, {n_rev} rev: mesh-order line fraction (+-0.5 of +-5 orders): mesh force "
          f"{f_force:.4f} (Hann {f_hann:.4f}), vertical {f_vert:.4f}; mean-speed resampling {f_const:.4f}")
    assert n_rev == 24
    assert f_vert >= 0.95 and f_force >= 0.95 and f_hann >= 0.95
    assert f_const < 0.1


def test_tach_edges_and_speed_follow_the_profile(runup):
    """The tach's rising edges are the pinion's whole revolutions: the speeds between them
    (`TableSpeed.from_tach`) equal the ramp's at the interval midpoints (exact for a linear
    ramp) within 2e-4, the output tach's half of it within 5e-4; the mean speed_in channel
    over 0.1 s windows equals the ramp's within 2e-4 (the pinion lags the motor only by the
    shaft's twist)."""
    sim, prof, res = runup
    table = TableSpeed.from_tach(res.channels["tach"][0], sim.fs_hz, 1, t0_s=float(res.t[0]))
    t_mid, n_tach = np.asarray(table.t_s), np.asarray(table.rps)
    assert len(t_mid) == 24
    np.testing.assert_allclose(n_tach, np.asarray(prof.speed_rps(jnp.asarray(t_mid))), rtol=2e-4)
    out = TableSpeed.from_tach(res.channels["tach_out"][0], sim.fs_hz, 1, t0_s=float(res.t[0]))
    ratio = 20 / 40                                        # khk: output turns at z_p / z_g
    assert len(np.asarray(out.t_s)) in (11, 12)
    np.testing.assert_allclose(np.asarray(out.rps), ratio * np.asarray(prof.speed_rps(out.t_s)), rtol=5e-4)
    sp = res.channels["speed_in"][0].reshape(10, -1)
    tw = res.t.reshape(10, -1)
    expected = np.asarray(prof.speed_rps(jnp.asarray(tw))).mean(1)
    np.testing.assert_allclose(sp.mean(1), expected, rtol=2e-4)
    assert res.speed_rps == pytest.approx(25.0, rel=1e-3)
    assert res.meta["speed_profile"]["kind"] == "ramp"


@pytest.fixture(scope="module")
def short_khk():
    """khk at 5 kHz, 0.2 s kept after 0.1 s (one build for the tests below)."""
    return Simulator(get_train("khk"), fs_hz=5000.0, duration_s=0.2, settle_s=0.1,
                     channels=("mesh_force_0", "vertical", "speed_in"))


def test_constant_profile_equals_the_scalar_path(short_khk):
    """ConstantSpeed / ConstantLoad give the scalar path's signals to 1e-6 of their range
    (1.4e-13 here). They are two compiled programs, and the acceleration amplifies round-off
    (a 1e-14 relative change of the speed moves khk's vertical acceleration by 1.3e-6 of its
    range, docs/calibration.md), so nothing tighter than the suite's 1e-6 floor is asserted."""
    ref = np.asarray(short_khk.run(20.0, 5.0))
    got = np.asarray(short_khk.run(ConstantSpeed(20.0), ConstantLoad(5.0)))
    scale = np.max(np.abs(ref), axis=1, keepdims=True)
    assert np.max(np.abs(got - ref) / scale) < 1e-6


def test_ramp_angle_closed_form_and_table_and_fluctuation():
    """The ramp's motor angle equals the closed form 2 pi [n0 t + (n1 - n0)(tau^2 / 2T +
    max(t - t1, 0))]; a table through the ramp's corners integrates to the same angle
    (piecewise linear: exact); a fluctuation's closed-form angle equals the trapezoid of
    its speed (1e-9), and its RMS over the common period is rms_pct % of the mean."""
    n0, n1, t0, t1 = 10.0, 40.0, 0.2, 1.2
    ramp = RampSpeed(n0, n1, t0, t1)
    t = np.linspace(0.0, 2.0, 4001)
    tau = np.clip(t - t0, 0.0, t1 - t0)
    closed = 2 * np.pi * (n0 * t + (n1 - n0) * (tau ** 2 / (2 * (t1 - t0)) + np.maximum(t - t1, 0.0)))
    model = OdeModel(system=None, speed_hz=ramp, load_nm=0.0, excitations=())
    np.testing.assert_allclose(np.asarray(jax_map(model.motor_angle, t)), closed, rtol=1e-12, atol=1e-12)
    table = TableSpeed([0.0, t0, t1, 3.0], [n0, n0, n1, n1])
    np.testing.assert_allclose(np.asarray(table.angle_rev(jnp.asarray(t))), closed / (2 * np.pi), rtol=1e-12)
    fl = FluctuatingSpeed(25.0, 2.0, 50.0, seed=3, n_components=16)
    tt = np.linspace(0.0, 16 / 50.0, 200_001)
    n = np.asarray(fl.speed_rps(jnp.asarray(tt)))
    trap = np.concatenate(([0.0], np.cumsum(0.5 * (n[1:] + n[:-1]) * np.diff(tt))))
    np.testing.assert_allclose(np.asarray(fl.angle_rev(jnp.asarray(tt))), trap, rtol=1e-9)
    assert np.std(n[:-1]) == pytest.approx(0.02 * 25.0, rel=1e-6)
    again = FluctuatingSpeed(25.0, 2.0, 50.0, seed=3, n_components=16)
    assert np.array_equal(np.asarray(again.lines.phase_rad), np.asarray(fl.lines.phase_rad))


def jax_map(f, t):
    import jax

    return jax.vmap(f)(jnp.asarray(t))


def test_periodic_load_appears_quasi_statically_in_the_mesh_force(short_khk):
    """A 10 Hz brake-torque fluctuation of 5 N m (first mode at 104 Hz: quasi-static, the
    dynamic factor 1 / (1 - (10/104)^2) = 1.009) appears in the mesh force at 10 Hz with
    amplitude dT / (r_b,gear cos beta_b) within 2 %; the same as an order-0.5 line at
    20 rps (same compiled code: only numbers change); the mean stays T / (r_b cos beta_b)."""
    sim = short_khk
    pair = sim.train.stages[0].geometry.to_runtime()
    f_per_nm = 1.0 / (float(pair.wheel("gear").r_base) * math.cos(float(pair.beta_b)))
    amps = []
    for speed, load in ((10.0, PeriodicLoad(10.0, 5.0, freq_hz=10.0)), (20.0, PeriodicLoad(10.0, 5.0, order=0.5))):
        res = sim.simulate(speed, load)
        F = res.channels["mesh_force_0"][0]
        X = np.fft.rfft(F - F.mean()) * 2 / len(F)
        k = int(round(10.0 * len(F) / sim.fs_hz))
        amps.append(abs(X[k]))
        assert F.mean() == pytest.approx(10.0 * f_per_nm, rel=2e-3)
        assert res.load_nm == 10.0 and res.meta["load_profile"]["kind"] == "periodic"
    print(f"\nload 5 N m at 10 Hz: mesh-force line {amps[0]:.2f} N (order 0.5 at 20 rps {amps[1]:.2f} N), "
          f"quasi-static {5 * f_per_nm:.2f} N")
    for a in amps:
        assert 5.0 * f_per_nm < a < 1.02 * 5.0 * f_per_nm      # quasi-static, slightly amplified


@pytest.mark.parametrize("make, field", [
    (lambda: ConstantSpeed(0.0), "rps"), (lambda: ConstantSpeed(2000.0), "rps"),
    (lambda: RampSpeed(10, -1, 0, 1), "end_rps"), (lambda: RampSpeed(10, 40, 1.0, 1.0), "t_end_s"),
    (lambda: RampSpeed(10, 40, -1.0, 1.0), "t_start_s"),
    (lambda: TableSpeed([0.0, 1.0, 1.0], [10, 20, 30]), "t_s"), (lambda: TableSpeed([0.0, 1.0], [10, 0]), "rps[1]"),
    (lambda: FluctuatingSpeed(20.0, 50.0, 10.0), "rms_pct"), (lambda: FluctuatingSpeed(20.0, 5.0, 0.0), "bandwidth_hz"),
    (lambda: FluctuatingSpeed(20.0, 5.0, 10.0, kind="pink"), "kind"),
    (lambda: ConstantLoad(-1.0), "load_nm"), (lambda: PeriodicLoad(10.0, 20.0, freq_hz=5.0), "amplitude_nm"),
    (lambda: PeriodicLoad(10.0, 2.0, freq_hz=-5.0), "freq_hz"), (lambda: PeriodicLoad(10.0, 2.0, order=0.0), "order"),
    (lambda: PeriodicLoad(10.0, 2.0), "freq_hz or order"), (lambda: RandomLoad(10.0, 30.0, 10.0), "rms_pct"),
    (lambda: RandomLoad(-3.0, 3.0, 10.0), "mean_nm"), (lambda: RandomLoad(3.0, 3.0, 10.0, seed=-1), "seed"),
])
def test_bad_profile_values_raise_naming_the_field(make, field):
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        make()


def test_operating_point_checks_the_profile_range(short_khk):
    """fs >= 6 x the largest mesh frequency of the profile, before any computation."""
    with pytest.raises(ValueError, match="fs_hz = 5000 .*maximum speed 90 rps"):
        short_khk.simulate(RampSpeed(10.0, 90.0, 0.05, 0.09), 5.0)
    with pytest.raises(ValueError, match="must be a number"):
        short_khk.simulate("fast", 5.0)


def test_cli_runup_with_tach_and_load_fluctuation(tmp_path, capsys):
    """`gearjax simulate --speed-profile ramp:... --load-fluct-pct --load-fluct-order
    --channels ... tach`: the saved tach resamples by angle; bad values exit 2, one line."""
    out = tmp_path / "r.npz"
    assert main(["simulate", "--preset", "khk", "--speed-profile", "ramp:10:20", "--duration-s", "0.1",
                 "--settle-s", "0.05", "--fs", "5000", "--channels", "vertical,speed_in,tach",
                 "--load-fluct-pct", "20", "--load-fluct-order", "1", "--out", str(out), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["speed_rps"] == pytest.approx(15.0, rel=1e-3)
    assert rep["load_profile"]["amplitude_nm"] == pytest.approx(2.0)
    d = np.load(out)
    assert set(np.unique(np.round(d["tach"][0]))) >= {0.0, 5.0}
    edges = float(rep["settle_s"]) + tach_edges(d["tach"][0], 5000.0)
    ramp = RampSpeed(10.0, 20.0, 0.05, 0.15)
    tt = np.linspace(0.05, 0.15, 100_001)
    assert edges[0] == pytest.approx(np.interp(1.0, np.asarray(ramp.angle_rev(jnp.asarray(tt))), tt), abs=1e-3)
    sp = d["speed_in"][0]
    assert sp[:50].mean() == pytest.approx(10.5, rel=2e-3) and sp[-50:].mean() == pytest.approx(19.5, rel=2e-3)
    for args in (["--speed-profile", "ramp:10"], ["--speed-profile", "ramp:10:4000"], ["--speed-fluct-pct", "-1"],
                 ["--load-fluct-pct", "200", "--load-fluct-order", "1"], ["--load-fluct-order", "1"],
                 ["--speed-rps", "20", "--speed-profile", "constant:10"], ["--channels", "vertical,nope"],
                 ["--speed-profile", "ramp:10:40", "--fs", "4000"]):
        assert main(["simulate", "--preset", "khk", *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error:"), (args, err)


def test_run_batch_takes_profile_lists_and_the_modal_solver_refuses_them(short_khk):
    """run_batch stacks a list of profiles (one per draw): draw 0 equals the single run
    (to the batched code's round-off);
    the fast modal solver, which supports scalars only, raises rather than accept one."""
    import gearjax

    one = np.asarray(short_khk.run(ConstantSpeed(20.0), ConstantLoad(5.0)))
    batch = np.asarray(short_khk.run_batch([ConstantSpeed(20.0), ConstantSpeed(25.0)], [ConstantLoad(5.0)] * 2, None))
    rel = np.max(np.abs(batch[0] - one), axis=1) / np.max(np.abs(one), axis=1)
    print(f"\nrun_batch vs run, per channel: {rel}")
    # vmapped matrix products round differently: mesh force and speed agree to ~5e-9, the
    # vertical acceleration (a small difference of large forces) to ~1.5e-6 of its range
    assert rel[0] < 1e-7 and rel[2] < 1e-7 and rel[1] < 1e-5
    assert batch[1, 2].mean() == pytest.approx(25.0, rel=1e-4)
    fast = gearjax.ModalSolver(short_khk)
    with pytest.raises((TypeError, ValueError)):
        fast.run_batch(ConstantSpeed(20.0), 5.0)
    with pytest.raises(ValueError, match="tach"):
        gearjax.ModalSolver(Simulator(get_train("khk"), fs_hz=5000.0, duration_s=0.01, channels=("tach",)))
