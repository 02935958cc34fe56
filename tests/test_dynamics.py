"""The dynamic model: against the group's spur model, exact linear solutions, energy,
step convergence, helical coupling, the two-stage train, gradients and bad input."""
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gearjax.dynamics.ode import OdeModel, static_equilibrium
from gearjax.dynamics.etdrk4 import etd_matrices, integrate
from gearjax.mesh.deviations import ProfileErrorSpec
from gearjax.dynamics.train import RigConfig
from gearjax.dynamics.assembly import assemble, natural_frequencies, with_damping
from gearjax.dynamics.simulate import Simulator
from gearjax.presets import get_train

REF_FREQS = [104.94, 574.511, 1951.54, 2002.37, 2002.37, 3688.01, 4475.88, 4475.88, 9117.55,
             14547.1, 14547.4, 69614, 69615.4]


def test_natural_frequencies_against_reference():
    s = assemble(get_train("bgu_spur_17_38"))
    f, _ = natural_frequencies(s.mass, s.K_mean())
    np.testing.assert_allclose(np.asarray(f), REF_FREQS, rtol=0.01)


@pytest.fixture(scope="module")
def bgu_sim():
    return Simulator(get_train("bgu_spur_17_38"), fs_hz=50_000.0, duration_s=0.2,
                     channels=("vertical", "horizontal", "speed_in"))


def _harmonics(x, fs, f0, ks):
    """Amplitudes of x at k f0 by projection (x spans whole periods of f0)."""
    t = np.arange(len(x)) / fs
    return np.array([2 * abs(np.mean(x * np.exp(-2j * np.pi * k * f0 * t))) for k in ks])


def test_bgu_ideal_against_reference(bgu_sim, ref_dir):
    """bgu_spur_17_38, ideal profile, 40 rps, 10 N m, against the group's model.

    Reference: vrt 181.3 g, hrz 66.0 g RMS (258.4 kHz, Newmark, nearest-sample GMS).
    gearjax gives about -1.8 % on both: its GMS is interpolated (not held per coarse
    sample), its integrator is fourth order at 10 us (vs Newmark at 3.9 us) and the
    sampling differs; the mesh-harmonic content around the 9.1 kHz mode agrees.
    """
    r = bgu_sim.simulate(40.0, 10.0)
    rms = r.rms()
    assert rms["vertical"] == pytest.approx(181.287, rel=0.10)
    assert rms["horizontal"] == pytest.approx(65.9831, rel=0.10)
    assert np.mean(r.channels["speed_in"]) == pytest.approx(40.0, rel=1e-3)
    ref = np.fromfile(ref_dir / "s17_38_ideal_signal.f32", "<f4").reshape(-1, 3).astype(float)
    fmesh = 40.0 * 17
    ks = np.arange(1, 25)
    # reference: 0.95 s kept = 646 mesh periods; ours: 0.2 s = 136 mesh periods
    a_ref = _harmonics(ref[:, 0] - ref[:, 0].mean(), 258_400.0, fmesh, ks)
    a_sim = _harmonics(r.channels["vertical"][0] - r.channels["vertical"][0].mean(), 50_000.0, fmesh, ks)
    top = np.argsort(a_ref)[::-1][:5]
    assert set(ks[top]) <= set(range(11, 17))
    np.testing.assert_allclose(a_sim[top], a_ref[top], rtol=0.15)


def test_bgu_din7_within_reference_seeds(bgu_sim, ref_dir):
    """DIN7: mean RMS over 5 draws within the reference's seeds (204.5-237.7 g) widened
    by 10 % each side. gearjax's DIN7 mean is ~12 % below the reference's mean: the
    reference looks its error force up by the prescribed motor angle, but its stiffness
    by the pinion state, so the two are offset by the static twist of the input shaft
    (0.025 mesh periods here); gearjax uses one phase for both."""
    seeds = np.loadtxt(ref_dir / "s17_38_din7_seeds.csv", delimiter=",", skiprows=1)[:, 1]
    r = bgu_sim.simulate(40.0, 10.0, spec=ProfileErrorSpec(grade=7), seed=0, draws=5)
    m = np.mean(np.std(r.channels["vertical"], axis=-1))
    assert seeds.min() * 0.9 <= m <= seeds.max() * 1.1
    ideal = bgu_sim.simulate(40.0, 10.0).rms()["vertical"]
    assert m > ideal                      # profile errors raise the vibration level


def test_step_convergence(bgu_sim):
    """The default step (10 us at 50 kHz) changes the RMS by under 0.5 % when halved."""
    fine = Simulator(get_train("bgu_spur_17_38"), fs_hz=50_000.0, duration_s=0.2, max_step_us=5.0,
                     channels=("vertical", "horizontal", "speed_in"))
    assert fine.steps == 2 * bgu_sim.steps
    a, b = bgu_sim.simulate(40.0, 10.0).rms(), fine.simulate(40.0, 10.0).rms()
    for ch in ("vertical", "horizontal"):
        assert abs(a[ch] / b[ch] - 1) < 0.005


def _constant_gms(system):
    return eqx.tree_at(lambda s: s.meshes[0].gms, system,
                       jnp.full_like(system.meshes[0].gms, system.meshes[0].k_mean))


@pytest.mark.parametrize("freq", [300.0, 3000.0, 9117.0])
def test_linear_frequency_response(freq):
    """Constant mesh stiffness, motor still, sinusoidal force on the pinion's y and theta:
    the steady state of every DOF matches (K - w^2 M + i w C)^-1 F within 0.5 %."""
    s = _constant_gms(assemble(get_train("bgu_spur_17_38")))
    n = s.n
    F = np.zeros(n)
    F[s.dof_names.index("y_pinion")] = 100.0
    F[s.dof_names.index("theta_pinion")] = 1.0
    w = 2 * np.pi * freq
    Fj = jnp.asarray(F)
    model = OdeModel(system=s, speed_hz=jnp.asarray(0.0), load_nm=jnp.asarray(0.0), excitations=(None,),
                     forcing=lambda t: Fj * jnp.sin(w * t))
    fs = 100_000.0
    n_per = int(round(fs / freq * 0 + 1))
    t_start, n_out = 0.4, 20_000                    # 0.2 s kept after 0.4 s of decay
    t, ys = jax.jit(lambda y0: integrate(model, y0, t_start, fs, n_out, 2))(jnp.zeros(2 * n))
    x = np.asarray(ys[:, :n])
    tt = np.asarray(t)
    # complex amplitude by projection over whole periods
    m = int(np.floor((tt[-1] - tt[0]) * freq)) / freq
    sel = tt - tt[0] < m
    X_sim = 2 * np.mean(x[sel] * np.exp(-1j * w * tt[sel])[:, None], axis=0) * 1j  # sin -> phasor
    K, M, C = np.asarray(s.K_mean()), np.diag(np.asarray(s.mass)), np.asarray(s.C)
    X = np.linalg.solve(K - w**2 * M + 1j * w * C, F)
    big = np.abs(X) > 1e-6 * np.abs(X).max()
    np.testing.assert_allclose(np.abs(X_sim[big]), np.abs(X[big]), rtol=5e-3)
    del n_per


def _energy(s, y):
    n = s.n
    x, v = y[..., :n], y[..., n:]
    K = s.K_mean()
    return 0.5 * jnp.einsum("...i,i,...i->...", v, s.mass, v) + 0.5 * jnp.einsum("...i,ij,...j->...", x, K, x)


def test_energy_conservation_undamped():
    """Undamped, constant mesh stiffness, motor held still, no excitation, released from a
    static deflection: the total energy stays constant within 1e-5 over 0.1 s.

    ETDRK4 integrates this linear time-invariant case exactly (the step is the matrix
    exponential itself, here from the closed-form modal propagators), so there is no
    truncation error to shrink with the step: the drift is round-off for the default
    step and its half alike (the scaling-and-squaring exponential, `method="expm"`,
    drifts ~3e-6 in the same test). The solver's fourth order is shown on a
    time-varying case in `test_fourth_order_on_time_varying_stiffness`."""
    s = _constant_gms(assemble(get_train("bgu_spur_17_38"), zeta=0.0))
    n = s.n
    f = np.zeros(n)
    f[s.dof_names.index("theta_pinion")] = 5.0
    f[s.dof_names.index("y_gear")] = 200.0
    x0 = jnp.linalg.solve(s.K_mean(), jnp.asarray(f))       # static deflection under f, then released
    model = OdeModel(system=s, speed_hz=jnp.asarray(0.0), load_nm=jnp.asarray(0.0), excitations=(None,))
    y0 = jnp.concatenate([x0, jnp.zeros(n)])
    drift = {}
    for steps in (2, 4):
        _, ys = integrate(model, y0, 1 / 50_000.0, 50_000.0, 5000, steps)
        e = np.asarray(_energy(s, ys))
        drift[steps] = np.max(np.abs(e / float(_energy(s, y0)) - 1))
        assert drift[steps] < 1e-5
        assert drift[steps] < 1e-10


def test_fourth_order_on_time_varying_stiffness():
    """Time-varying (smooth, helical) GMS at 40 rps: the error at 10 ms shrinks ~16x per
    halving of the step (fourth order); the reference solution uses 16 steps."""
    s = assemble(get_train("khk"))
    model = OdeModel(system=s, speed_hz=jnp.asarray(40.0), load_nm=jnp.asarray(10.0), excitations=(None,),
                     phase="nominal")
    x0, v0 = static_equilibrium(model)
    y0 = jnp.concatenate([x0, v0])
    n = s.n
    d = {}
    for steps in (1, 2, 16):
        _, ys = integrate(model, y0, 0.01, 10_000.0, 2, steps)
        d[steps] = np.asarray(ys[-1, :n]) @ np.asarray(s.meshes[0].h0)
    e1, e2 = abs(d[1] - d[16]), abs(d[2] - d[16])
    assert e1 / e2 > 8.0


@pytest.fixture(scope="module")
def khk_axial():
    """khk at helix angles 0, 2, 4 deg, all with the GMS table of the 2 deg pair, so that
    only the projection of the mesh force (cos / sin of the base helix angle) differs."""
    from gearjax.dynamics.etdrk4 import etd_matrices

    out = {}
    gms2 = None
    for beta in (2.0, 0.0, 4.0):
        sim = Simulator(get_train("khk", helix_angle_deg=beta), fs_hz=40_000.0, duration_s=0.05,
                        settle_s=0.1, channels=("axial", "acc_psi_pinion", "acc_phi_pinion", "vertical"))
        if gms2 is None:
            gms2 = sim.system.meshes[0].gms
        system = with_damping(eqx.tree_at(lambda s: s.meshes[0].gms, sim.system, gms2), sim.train.rig)
        y = np.asarray(sim.run(40.0, 10.0, system=system, mats=etd_matrices(system, sim.h, sim.squarings)))
        out[beta] = {nm: float(np.std(y[i])) for i, nm in enumerate(sim.channel_names)}
    return out


def test_helical_axial_and_tilt_scale_with_sin_beta(khk_axial):
    """Axial and tilt responses come from the axial component of the mesh force: they
    vanish at beta = 0 and grow like sin(beta_b) (small angles: 2 -> 4 deg doubles)."""
    r0, r2, r4 = khk_axial[0.0], khk_axial[2.0], khk_axial[4.0]
    bb = {b: math.atan(math.tan(math.radians(b)) * math.cos(math.atan(math.tan(math.radians(20)) / math.cos(math.radians(b)))))
          for b in (2.0, 4.0)}
    for ch in ("axial", "acc_psi_pinion"):
        assert r0[ch] < 1e-8 * r0["vertical"]          # round-off
        assert r2[ch] > 1e-3 * r2["vertical"]
        ratio = r4[ch] / r2[ch]
        expect = math.sin(bb[4.0]) / math.sin(bb[2.0])
        assert ratio == pytest.approx(expect, rel=0.05)


def test_two_stage_spectrum_shows_both_meshes():
    """phm09_helical: orders 16 (input mesh) and 8 (intermediate mesh) of the input shaft
    and their harmonics stand out of the spectrum."""
    sim = Simulator(get_train("phm09_helical"), fs_hz=20_000.0, duration_s=0.2, settle_s=0.1,
                    channels=("vertical", "input", "output"))
    fin = 30.0
    r = sim.simulate(fin, 20.0)                 # ideal profiles: the GMS of both meshes
    x = r.channels["vertical"][0] - r.channels["vertical"][0].mean()
    amps = np.abs(np.fft.rfft(x)) * 2 / len(x)
    f = np.fft.rfftfreq(len(x), 1 / 20_000.0)
    floor = np.median(amps)
    for order in (8, 16, 24, 32, 48):      # mesh 2: 8, 16, 24 ...; mesh 1: 16, 32, 48
        k = np.argmin(np.abs(f - order * fin))
        assert amps[k - 1:k + 2].max() > 10 * floor, order
    # each shaft's sensor sees its own mesh: order 16 on the input, order 8 on the output
    for ch, order in (("input", 16), ("output", 8)):
        x = r.channels[ch][0] - r.channels[ch][0].mean()
        a = np.abs(np.fft.rfft(x)) * 2 / len(x)
        k = np.argmin(np.abs(f - order * fin))
        assert a[k - 1:k + 2].max() > 10 * np.median(a), (ch, order)


def test_gradients_match_finite_differences():
    """d RMS / d zeta and d RMS / d (error scale), vmapped over 4 draws, vs central FD."""
    sim = Simulator(get_train("bgu_spur_17_38"), fs_hz=40_000.0, duration_s=0.01, settle_s=0.01,
                    channels=("vertical",), phase="nominal")
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(3), i))(jnp.arange(4))
    exc = sim.draw_excitations(keys, ProfileErrorSpec(grade=7))

    def rms(zeta, scale):
        s = with_damping(sim.system, sim.train.rig, zeta)
        m = etd_matrices(s, sim.h, sim.squarings)
        e = tuple(x.scaled(scale) for x in exc)
        y = jax.vmap(lambda ee: sim._run(s, m, jnp.asarray(40.0), jnp.asarray(10.0), ee))(e)[:, 0]
        return jnp.mean(jnp.std(y, axis=-1))

    f = jax.jit(rms)
    gz, gs = jax.jit(jax.grad(rms, argnums=(0, 1)))(0.05, 1.0)
    # Central FD, Richardson-extrapolated (h, h/2) to cancel the h^2 truncation; h is
    # kept above the ~1e-7 relative round-off of the propagators.
    cd = lambda fn, h: (fn(h) - fn(-h)) / (2 * h)
    rich = lambda fn, h: (4 * cd(fn, h / 2) - cd(fn, h)) / 3
    fdz = rich(lambda d: f(0.05 + d, 1.0), 6e-4)
    fds = rich(lambda d: f(0.05, 1.0 + d), 2e-3)
    assert float(gz) == pytest.approx(float(fdz), rel=1e-4)
    assert float(gs) == pytest.approx(float(fds), rel=1e-4)
    # more profile error, more vibration. (d/d zeta is positive over this short window:
    # the modal damping also drags on the rigid rotation, C v_rigid != 0, which raises the
    # transmitted torque and the parametric excitation - as in the group's model.)
    assert float(gs) > 0


@pytest.mark.parametrize("kw,field", [
    (dict(speed_rps=-1.0, load_nm=10.0), "speed_rps"),
    (dict(speed_rps=40.0, load_nm=-5.0), "load_nm"),
    (dict(speed_rps=600.0, load_nm=10.0), "fs_hz"),    # fs below twice the 3rd mesh harmonic
])
def test_bad_operating_point(bgu_sim, kw, field):
    with pytest.raises(ValueError, match=field):
        bgu_sim.check_operating_point(**kw)


@pytest.mark.parametrize("kw,field", [
    (dict(fs_hz=-1.0, duration_s=0.1), "fs_hz"),
    (dict(fs_hz=50e3, duration_s=-0.1), "duration_s"),
    (dict(fs_hz=50e3, duration_s=0.1, zeta=1.2), "zeta"),
])
def test_bad_simulator_args(kw, field):
    with pytest.raises(ValueError, match=field):
        Simulator(get_train("bgu_spur_17_38"), **kw)


def test_bad_rig_and_preset():
    with pytest.raises(ValueError, match="zeta"):
        RigConfig(zeta=-0.1)
    with pytest.raises(ValueError, match="preset"):
        get_train("nope")


@pytest.mark.parametrize("args", [
    ["simulate", "--speed-rps", "-40"], ["simulate", "--load-nm", "-1"], ["simulate", "--duration-s", "0"],
    ["simulate", "--fs", "-5"], ["simulate", "--zeta", "1.5"], ["simulate", "--preset", "nope"],
    ["simulate", "--fs", "1000"],
])
def test_cli_bad_input_exits_2(args, capsys):
    from gearjax.cli.app import main

    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")
