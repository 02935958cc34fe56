"""The modal solver (gearjax.dynamics.modal): its exact pieces against closed forms, its
signals against the Simulator's converged ETDRK4 on short signals, gradients against
finite differences, the float32 path, per-draw GMS tables, chunking and bad input.
Small sizes: a few draws, tens of milliseconds of signal."""
import math
from unittest import mock

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from _fd import richardson
from gearjax.dynamics.assembly import assemble
from gearjax.dynamics.etdrk4 import _block_fn
from gearjax.dynamics.modal import BatchedGMS, ModalETDRK4, ModalSolver, _build_plan, _gamma, gms_jump_cells
from gearjax.dynamics.simulate import Simulator
from gearjax.mesh.deviations import ProfileErrorSpec
from gearjax.presets import get_train
from gearjax.random import draw_keys

FS = 50_000.0


def _rel_rms(y, yr):
    """Relative RMS (mean removed) difference per channel, and the sample-wise error."""
    return np.std(y, -1) / np.std(yr, -1) - 1.0, np.sqrt(np.mean((y - yr) ** 2, -1)) / np.std(yr, -1)


@pytest.fixture(scope="module")
def khk_pair():
    """khk, DIN 7 draws (2), 20 ms kept after 100 ms, against ETDRK4 at 2.5 us."""
    ch = ("vertical", "dte_0", "mesh_force_0", "speed_in")
    ref = Simulator(get_train("khk"), fs_hz=FS, duration_s=0.02, settle_s=0.1, max_step_us=2.5, channels=ch)
    exc = ref.draw_excitations(draw_keys(1, [0, 1]), ProfileErrorSpec(grade=7))
    yr = np.asarray(ref.run_batch(jnp.full(2, 40.0), jnp.full(2, 10.0), exc))
    return ref, exc, yr


def test_is_a_diffrax_solver():
    assert isinstance(ModalETDRK4(), diffrax.AbstractSolver)


def _released_run(solver, speeds, loads, y_start):
    """`ModalSolver.__call__` with the initial modal state moved by y_start (2 n_active,):
    the solver starts from the static equilibrium at the given load (`ModalSolver._draws`);
    adding y_start gives a start away from it (one compiled program for every start,
    load and perturbed plan of the same structure)."""
    orig = ModalSolver._draws

    def draws(self, *a):
        dr, Y0 = orig(self, *a)
        return dr, Y0 + y_start[:, None].astype(Y0.dtype)

    with mock.patch.object(ModalSolver, "_draws", draws):
        return solver(speeds, loads)


_released_jit = eqx.filter_jit(_released_run)


def test_free_response_is_exact():
    """Constant mesh stiffness (the GMS table flattened to its mean), no damping, no
    profile error: the system is M u'' + K u = F with K = K0 + k_mean H constant. Released
    at rest from the static deflection x_s = K^-1 F(T0) under the brake torque T0 = 10 N m
    and simulated at load 0, every mode oscillates at its own frequency: the mesh
    deflection is d(t) = h0 . u(t) = sum_i (h0 . phi_i) (phi_i^T M x_s) cos(w_i t), the
    modes (phi_i, w_i) of (K, M) from scipy.linalg.eigh here, independently of the
    solver's modal basis. The linear part of the solver is exact (the propagator e^{Bh}
    in closed form), so it agrees at every sample to round-off: achieved 7.8e-12 of the
    oscillation's amplitude (0.93 um), asserted at 1e-6 (the floor for round-off across
    CPUs). The same solver with its modal frequencies scaled by 1 + 1e-3 (the propagator
    perturbed) is 5.4e-3 off and fails the same assertion (checked below; its e^{Bh}
    scaled by 1 + 1e-3 instead: 1.6, checked once by hand). Loaded and at rest (load T0,
    started at its equilibrium): d = h0 . x_s, constant, to the same tolerance."""
    from scipy.linalg import eigh

    train = get_train("bgu_spur_17_38")
    # 10 ms: a whole period of the slowest mode (104.9 Hz, the reference's first natural
    # frequency) and 91 of the 9118 Hz mode, the one the mesh excites most
    sim = Simulator(train, fs_hz=FS, duration_s=0.01, settle_s=0.0, channels=("dte_0",), zeta=0.0,
                    phase="nominal")
    s = sim.system
    m0 = s.meshes[0]
    flat = eqx.tree_at(lambda z: z.meshes[0].gms, s, jnp.full_like(m0.gms, m0.k_mean))
    solver = ModalSolver(sim.with_system(flat))
    assert solver.st.gms_cells == ((),)
    # the closed form, from the assembled matrices
    h0, h1 = np.asarray(m0.h0), np.asarray(m0.h1)
    K = np.asarray(s.K0) + float(m0.k_mean) * (np.outer(h0, h0) + float(m0.ez2) * np.outer(h1, h1))
    mass = np.asarray(s.mass)
    w2, V = eigh(K, np.diag(mass))                 # V^T M V = I
    assert np.all(w2 > 0)
    T0 = 10.0
    F = np.zeros(s.n)
    F[s.brake_dof] = -np.sign(float(s.speed_ratio[s.brake_dof])) * T0     # the brake opposes the rotation
    x_s = np.linalg.solve(K, F)
    t = np.arange(sim.n_out) / FS
    d_free = ((h0 @ V) * (V.T @ (mass * x_s))) @ np.cos(np.sqrt(w2)[:, None] * t[None, :])
    amp = np.max(np.abs(d_free))
    assert amp > 0.5 * abs(h0 @ x_s)               # a real oscillation about 0
    # the start x_s in the solver's modal coordinates (q = Phi^T M u, at rest)
    Phi = np.asarray(solver.system.modal_phi)[:, list(solver.st.active)]
    y_start = jnp.asarray(np.concatenate([Phi.T @ (mass * x_s), np.zeros(Phi.shape[1])]))
    sp = jnp.array([40.0])

    def dte(slv, load, start):
        return np.asarray(_released_jit(slv, sp, jnp.array([load]), start))[0, 0]

    tol = 1e-6 * amp
    y = dte(solver, 0.0, y_start)
    assert np.max(np.abs(y - d_free)) <= tol, np.max(np.abs(y - d_free)) / amp
    # unloaded, at its equilibrium: nothing moves; loaded, at its own: the static deflection
    assert np.max(np.abs(dte(solver, 0.0, 0 * y_start))) <= tol
    assert np.max(np.abs(dte(solver, T0, 0 * y_start) - h0 @ x_s)) <= tol
    # the check can fail: the propagator of modal frequencies 1e-3 off
    off = solver.with_system(eqx.tree_at(lambda z: z.modal_omega, solver.system,
                                         solver.system.modal_omega * (1.0 + 1e-3)))
    err = np.max(np.abs(dte(off, 0.0, y_start) - d_free))
    assert err > 1e3 * tol, err / amp                   # measured 5.4e-3 of the amplitude


def test_jump_and_kink_corrections_are_exact():
    """The first-order hold of a step (and a ramp) starting inside a step, plus its event
    correction, equals the exact response -b0 Gamma_k(h - sigma) of the continued
    (zero) function: the tail sums remove exactly the samples after the event (achieved
    6.6e-16, an identity of the same floats summed in another order); and Gamma_k agrees
    with a 20 000-point midpoint quadrature of the mode blocks' exponential to 2.5e-9 (the
    rule's own error: achieved 1.25e-9, the ramp's; the step's 4.8e-10; 2x margin)."""
    sim = Simulator(get_train("bgu_spur_17_38"), fs_hz=FS, duration_s=0.002, settle_s=0.0)
    solver = ModalSolver(sim, n_sub=8)
    pl, st = solver.plan, solver.st
    h, M = st.h, st.M
    dl = h / M
    ts = np.arange(M + 1) * dl
    Wx, T0, T1 = (np.asarray(a) for a in (pl.Wx[0], pl.T0[0, 0], pl.T1[0, 0]))
    for frac in (0.05, 0.37, 0.81):
        sigma = frac * h
        kk = int(math.ceil(sigma / dl - 1e-9) - 1)
        step = (ts >= sigma).astype(float)
        ramp = np.clip(ts - sigma, 0.0, None)
        assert np.max(np.abs(Wx @ step - T0[:, kk])) <= 1e-12 * np.max(np.abs(Wx @ step))
        assert np.max(np.abs(Wx @ ramp - (T1[:, kk] - sigma * T0[:, kk]))) <= 1e-12 * np.max(np.abs(Wx @ ramp))
        tau = h - sigma
        u = (np.arange(20_000) + 0.5) * tau / 20_000
        E = [np.asarray(v) for v in _block_fn(pl.w[:, None], pl.c[:, None], u[None, :], 0)]
        for order in (0, 1):
            gq, gp = (np.asarray(v) for v in _gamma(pl.w, pl.c, tau, order))
            wgt = (tau - u) ** order
            np.testing.assert_allclose(gq, (E[1] * wgt).sum(1) * tau / 20_000, rtol=2.5e-9)
            np.testing.assert_allclose(gp, (E[3] * wgt).sum(1) * tau / 20_000, rtol=2.5e-9)


def test_gms_jump_cells():
    """The spur table's two jumps (a pair entering at tau = 0, leaving at eps - 1) are found;
    the helical table (slices enter gradually) has none."""
    spur = assemble(get_train("bgu_spur_17_38")).meshes[0].gms
    cells = gms_jump_cells(spur)
    n = spur.shape[0]
    eps = 1.60909987
    assert len(cells) == 2
    assert min(abs(c + 0.5 - n) for c in cells) < 1.0 or min(abs(c + 0.5) for c in cells) < 1.0
    assert min(abs((c + 0.5) / n - (eps - 1.0)) for c in cells) < 2.0 / n
    assert gms_jump_cells(assemble(get_train("khk")).meshes[0].gms) == ()


def test_against_reference_khk_state_phase(khk_pair):
    """khk, DIN 7, the state phase (the Simulator's default): RMS within 0.15 % and the
    sample-wise error under 1 % of the RMS on every channel. Achieved at the default 20 us
    steps with 16 sub-samples: 0.101 % (mesh force, draw 0) and 0.49 % (mesh force, draw
    1): 1.5x and 2x margins; at 10 us steps (the default before, 8 sub-samples) 0.084 % and
    0.23 %, against a limit of 0.1 %. The reference itself is 0.023 % off ETDRK4 at
    0.625 us in RMS (docs/performance.md)."""
    ref, exc, yr = khk_pair
    solver = ModalSolver(ref)
    assert (solver.st.S, solver.st.M) == (1, 16)
    y = np.asarray(solver.run_batch(np.full(2, 40.0), np.full(2, 10.0), exc))
    rms, err = _rel_rms(y, yr)
    assert np.max(np.abs(rms)) < 1.5e-3
    assert np.max(err) < 1e-2


def test_nominal_phase_is_the_same_ode():
    """In the nominal phase both solve the same linear time-varying ODE: at 8 steps per
    sample (the reference's 2.5 us) the modal solver agrees to 5e-4 of the RMS sample-wise
    (its sub-sampled force is finer than the reference's stages; achieved 2.5e-4, vertical)
    and to 3e-4 in RMS (achieved 1.7e-4): 2x and 1.8x margins."""
    ch = ("vertical", "dte_0")
    ref = Simulator(get_train("khk"), fs_hz=FS, duration_s=0.01, settle_s=0.05, max_step_us=2.5, channels=ch,
                    phase="nominal")
    yr = np.asarray(ref.run(40.0, 10.0))[None]
    y = np.asarray(ModalSolver(ref, steps_per_sample=8).run_batch([40.0], [10.0]))
    rms, err = _rel_rms(y, yr)
    assert np.max(err) < 5e-4, err
    assert np.max(np.abs(rms)) < 3e-4, rms


@pytest.mark.parametrize("fs,settle_s,steps", [
    (FS, 0.1, (4, 8, 8)),               # 50 kHz: 4 steps of 5 us per sample, blocks of 8
    (258_400.0, 0.02, (1, 32, 8)),      # the group's rate: one 3.87 us step per sample, blocks of 32
])
def test_against_reference_spur_with_jumps(fs, settle_s, steps):
    """bgu_spur_17_38 (GMS jumps: pairs entering and leaving), DIN 7 (the profile force
    jumps at engagement), state phase, at the default steps (at most 5 us whatever the rate)
    and blocks (at most 0.16 ms and 32 samples above 50 kHz): RMS within 0.045 % against
    ETDRK4 at 2.5 us (achieved 0.023 % at 50 kHz and 0.022 % at 258.4 kHz on both channels:
    2x margin). At 258.4 kHz after a 20 ms settle: the comparison is of one initial-value
    problem, not of a settled record."""
    ch = ("vertical", "horizontal")
    ref = Simulator(get_train("bgu_spur_17_38"), fs_hz=fs, duration_s=0.02, settle_s=settle_s, max_step_us=2.5,
                    channels=ch)
    exc = ref.draw_excitations(draw_keys(4, [0]), ProfileErrorSpec(grade=7))
    yr = np.asarray(ref.run_batch(jnp.array([40.0]), jnp.array([10.0]), exc))
    solver = ModalSolver(ref)
    assert (solver.st.S, solver.st.K, solver.st.M) == steps and len(solver.st.gms_cells[0]) == 2
    y = np.asarray(solver.run_batch([40.0], [10.0], exc))
    rms, _ = _rel_rms(y, yr)
    assert np.max(np.abs(rms)) < 4.5e-4, rms


def test_float32_path(khk_pair):
    """float32 chain and outputs against float64: RMS within 2.4e-5, sample-wise error
    under 1.8e-4 of the RMS (achieved 1.18e-5, vertical of draw 1, and 8.9e-5: float32's
    round-off accumulated over the chain; 2x margins)."""
    ref, exc, _ = khk_pair
    sp, ld = np.full(2, 40.0), np.full(2, 10.0)
    y64 = np.asarray(ModalSolver(ref).run_batch(sp, ld, exc))
    y32 = ModalSolver(ref, dtype="float32").run_batch(sp, ld, exc)
    assert y32.dtype == jnp.float32
    rms, err = _rel_rms(np.asarray(y32, dtype=float), y64)
    assert np.max(np.abs(rms)) < 2.4e-5, rms
    assert np.max(err) < 1.8e-4, err


def test_lanes_are_independent(khk_pair):
    """At a fixed batch width and lane (the dataset runner aligns blocks of `vmap_width`
    draws to the global sample index), a draw's signal does not depend on the other
    lanes: changing draw 1 leaves draw 0 bit for bit; another lane or width agrees to
    round-off (XLA's CPU kernels may round by position)."""
    ref, exc, _ = khk_pair
    solver = ModalSolver(ref)
    sp, ld = np.array([40.0, 35.0]), np.full(2, 10.0)
    both = np.asarray(solver.run_batch(sp, ld, exc))
    other = jax.tree_util.tree_map(lambda v: v[::-1], exc)
    changed = np.asarray(solver.run_batch(np.array([40.0, 30.0]), ld,
                                          jax.tree_util.tree_map(lambda a, b: a.at[1].set(b[1] * 0.5), exc, other)))
    np.testing.assert_array_equal(changed[0], both[0])
    assert np.max(np.abs(changed[1] - both[1])) > 1e-3 * np.abs(both[1]).max()
    one = np.asarray(solver.run_batch(sp[:1], ld[:1], jax.tree_util.tree_map(lambda v: v[:1], exc)))
    np.testing.assert_allclose(one[0], both[0], rtol=1e-6, atol=1e-6 * np.abs(both[0]).max())


def test_batched_gms_tables():
    """Per-draw GMS tables (the modal basis and C stay the system's): draw 0 with the
    system's own table reproduces the shared-table run exactly; draw 1 with a table of the
    same mean and 1.3x the variation matches ETDRK4 at 2.5 us on a system holding that
    table within 0.5 % RMS (achieved 0.35 %, mesh force); draw 2, 10 % stiffer everywhere,
    keeps the mean mesh force (the load's) within 5e-4 and compresses the mesh by 1/1.1 on
    average (static balance) within 3.5e-4 (achieved -2.5e-4 and 1.8e-4: 2x margins)."""
    train = get_train("bgu_spur_17_38")
    ch = ("vertical", "mesh_force_0", "dte_0")
    sim = Simulator(train, fs_hz=FS, duration_s=0.01, settle_s=0.05, channels=ch, phase="nominal")
    g = np.asarray(sim.system.meshes[0].gms)
    g13 = g.mean() + 1.3 * (g - g.mean())
    tabs = BatchedGMS.from_tables(np.stack([g, g13, 1.1 * g]))
    assert np.asarray(tabs.cells).shape == (3, 2)
    solver = ModalSolver(sim)
    y = np.asarray(solver.run_batch([40.0] * 3, [10.0] * 3, gms=(tabs,)))
    y0 = np.asarray(solver.run_batch([40.0], [10.0]))
    assert np.all(np.max(np.abs(y[0] - y0[0]), -1) <= 1e-9 * np.max(np.abs(y0[0]), -1))
    ref = Simulator(train, fs_hz=FS, duration_s=0.01, settle_s=0.05, channels=ch, phase="nominal",
                    max_step_us=2.5)
    ref = ref.with_system(eqx.tree_at(lambda s: s.meshes[0].gms, ref.system, jnp.asarray(g13)))
    yr = np.asarray(ref.run(40.0, 10.0))
    rms, _ = _rel_rms(y[1:2], yr[None])
    assert np.max(np.abs(rms)) < 5e-3
    assert abs(np.std(y[1, 0]) / np.std(y[0, 0]) - 1.0) > 0.05          # the variation matters
    assert y[2, 1].mean() == pytest.approx(y[0, 1].mean(), rel=5e-4)
    assert y[2, 2].mean() == pytest.approx(y[0, 2].mean() / 1.1, rel=3.5e-4)


def test_gradients_match_finite_differences():
    """d RMS / d zeta and d RMS / d (error scale) through the modal solver (diffrax,
    RecursiveCheckpointAdjoint), 2 draws, against Richardson-extrapolated central
    differences: d / d zeta within 1.3e-6 (achieved 6.4e-7, the differences' h^4
    truncation: 2x margin), d / d scale within 1e-6 (achieved 6e-13: the RMS is the square
    root of a quadratic in the scale, which the extrapolation follows closely; the floor
    for round-off across CPUs). Before: 1e-4 for both."""
    sim = Simulator(get_train("bgu_spur_17_38"), fs_hz=40_000.0, duration_s=0.006, settle_s=0.004,
                    channels=("vertical",), phase="nominal")
    exc = sim.draw_excitations(draw_keys(3, np.arange(2)), ProfileErrorSpec(grade=7))
    solver = ModalSolver(sim)
    rig = sim.train.rig
    sp, ld = jnp.full(2, 40.0), jnp.full(2, 10.0)

    def rms(zeta, scale):
        e = tuple(x.scaled(scale) for x in exc)
        y = solver.with_damping(zeta, rig)(sp, ld, e, exc_events=(True,))[:, 0]
        return jnp.mean(jnp.std(y, axis=-1))

    # one compiled program for both: the reverse-mode compile is most of this test's cost, and
    # value_and_grad's value is rms itself (a separate forward program cost ~20 s more to build)
    vg = jax.jit(jax.value_and_grad(rms, argnums=(0, 1)))
    f = lambda zeta, scale: vg(zeta, scale)[0]
    gz, gs = vg(0.05, 1.0)[1]
    fdz = richardson(lambda d: f(0.05 + d, 1.0), 6e-4)
    fds = richardson(lambda d: f(0.05, 1.0 + d), 2e-3)
    assert float(gz) == pytest.approx(float(fdz), rel=1.3e-6)
    assert float(gs) == pytest.approx(float(fds), rel=1e-6)
    assert float(gs) > 0            # larger profile errors, more vibration


@pytest.mark.parametrize("preset,fs,kw,expect", [
    ("khk", FS, dict(), (1, 16)),                            # state phase, no jumps: 20 us, 1.25 us sub-samples
    ("khk", FS, dict(phase="nominal"), (2, 8)),              # nominal: 10 us (20 us: 2.0 % off in harmonics)
    ("khk", 20_000.0, dict(), (3, 14)),                      # 16.7 us steps, 1.19 us sub-samples
    ("khk", FS, dict(steps_per_sample=2), (2, 8)),           # explicit steps: 8 sub-samples, as before
    ("khk", FS, dict(n_sub=4), (1, 4)),
    ("bgu_spur_17_38", FS, dict(), (4, 8)),                  # GMS jumps: 5 us
    ("bgu_spur_17_38", 100_000.0, dict(), (2, 8)),           # 5 us: no floor of 4 steps per sample
    ("bgu_spur_17_38", 258_400.0, dict(), (1, 8)),           # 3.87 us: one step per sample
])
def test_default_steps(preset, fs, kw, expect):
    """The default steps and sub-samples per output sample that the accuracy table of
    docs/performance.md was measured with (benchmarks/accuracy_fast.py)."""
    sim = Simulator(get_train(preset), fs_hz=fs, duration_s=0.002, settle_s=0.0)
    solver = ModalSolver(sim, **kw)
    assert (solver.st.S, solver.st.M) == expect
    assert solver.st.h / solver.st.M <= 1.25e-6 * (1 + 1e-6) or "n_sub" in kw


@pytest.mark.parametrize("kw,field", [
    (dict(steps_per_sample=0), "steps_per_sample"),
    (dict(n_sub=3), "n_sub"),
    (dict(block=0), "block"),
    (dict(dtype="float16"), "dtype"),
    (dict(phase="static"), "phase"),
    (dict(max_speed_rps=-1.0), "max_speed_rps"),
    (dict(excitation_table=3), "excitation_table"),
])
def test_bad_options(kw, field):
    sim = Simulator(get_train("khk"), fs_hz=FS, duration_s=0.002, settle_s=0.0)
    with pytest.raises(ValueError, match=field):
        ModalSolver(sim, **kw)


def test_bad_inputs():
    sim = Simulator(get_train("khk"), fs_hz=FS, duration_s=0.002, settle_s=0.0)
    solver = ModalSolver(sim)
    with pytest.raises(ValueError, match="speed_rps"):
        solver.run_batch([-1.0], [10.0])
    with pytest.raises(ValueError, match="speed_rps"):
        solver.run_batch([400.0], [10.0])
    with pytest.raises(ValueError, match="load_nm"):
        solver.run_batch([40.0], [-1.0])
    with pytest.raises(ValueError, match="excitations"):
        solver.run_batch([40.0], [10.0], excitations=(None, None))
    with pytest.raises(ValueError, match="sim"):
        ModalSolver(get_train("khk"))
    with pytest.raises(ValueError, match="contact_loss"):
        ModalSolver(Simulator(get_train("khk"), fs_hz=FS, duration_s=0.002, settle_s=0.0, contact_loss=True))


def test_faulted_tables_over_several_mesh_periods():
    """Tooth faults (`gearjax.mesh.faults`): the GMS table spans the faulted wheel's
    revolution, its jump cells carry one increment per mesh period. khk, a missing pinion
    tooth, and bgu 17:38, a broken gear tooth, state phase, against ETDRK4 at 2.5 us over
    one revolution of the faulted wheel: RMS and kurtosis (the fault's impulses) within
    the tolerances below, 1.8x the achieved errors (before: 0.5 % and 2 % for every case,
    3-15x). A fault that removes all contact is refused in the state phase, and in the
    nominal phase agrees as closely."""
    from scipy.stats import kurtosis

    from gearjax.mesh import faults as F

    # (preset, fault, record [s], phase, RMS tolerance, kurtosis tolerance): achieved RMS
    # 0.189 %, 0.034 %, 0.071 %, kurtosis 0.44 %, 0.20 %, 0.013 %
    cases = (("khk", F.MissingTooth(wheel="pinion", tooth=3), 0.026, "state", 3.5e-3, 8e-3),
             ("bgu_spur_17_38", F.ToothBreakage(), 0.057, "state", 6e-4, 3.5e-3),
             ("bgu_spur_17_38", F.MissingTooth(tooth=5), 0.057, "nominal", 1.3e-3, 2.5e-4))
    for preset, fault, dur, phase, tol_rms, tol_kurt in cases:
        kw = dict(fs_hz=FS, duration_s=dur, settle_s=0.02, channels=("vertical",), phase=phase)
        sim = Simulator(get_train(preset), faults=[fault], **kw)
        assert sim.system.meshes[0].n_periods > 1
        yr = np.asarray(Simulator(get_train(preset), faults=[fault], max_step_us=2.5, **kw).run(40.0, 10.0))
        y = np.asarray(ModalSolver(sim).run_batch([40.0], [10.0]))[0]
        e_rms = np.max(np.abs(np.std(y, -1) / np.std(yr, -1) - 1.0))
        assert e_rms < tol_rms, (preset, e_rms)
        kr = kurtosis(yr, -1)
        e_kurt = np.max(np.abs(kurtosis(y, -1) / kr - 1.0))
        assert e_kurt < tol_kurt, (preset, e_kurt)
        assert float(kr.min()) > 1.0             # the fault's impulses are there
    with pytest.raises(ValueError, match="phase = 'state'"):
        ModalSolver(Simulator(get_train("bgu_spur_17_38"), faults=[F.MissingTooth(tooth=5)], fs_hz=FS,
                              duration_s=0.002, settle_s=0.0))
