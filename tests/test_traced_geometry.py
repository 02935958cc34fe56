"""A stage's geometry as traced parameters (issue 17 item 1, geometry class): the traced
system and excitation equal a fresh assembly of the train with that geometry, and the
gradients with respect to module, helix angle, face width, pressure angle and tip relief
through the GMS, the assembly and the modes, and through the `ModalSolver` and the
`Simulator` as well, equal central finite differences to 1e-4 (the tip relief's through the
solver along its tangent of the system: its effect on the RMS is below FD's reach in u)."""
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from _fd import richardson
from gearjax.dynamics.assembly import assemble
from gearjax.dynamics.modal import ModalSolver
from gearjax.dynamics.simulate import Simulator
from gearjax.dynamics.traced_geometry import GEOMETRY_PARAMS, geometry_excitations, with_geometry
from gearjax.mesh.deviations import ProfileErrorSpec
from gearjax.mesh.stiffness import GMSOptions, gms_method
from gearjax.presets import get_train
from gearjax.random import draw_keys

VALUES = dict(module_mm=2.2, helix_angle_deg=19.0, face_width_mm=23.0, pressure_angle_deg=21.0,
              tip_relief_length_mm=1.2, tip_relief_depth_um=12.0)


def _rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_traced_geometry_equals_a_fresh_assembly():
    train = get_train("khk", tip_relief=True)
    got = with_geometry(assemble(train), train, **VALUES)
    want = assemble(get_train("khk", tip_relief=True, **VALUES))
    for f in ("mass", "K0", "modal_omega", "C"):
        assert _rel(getattr(got, f), getattr(want, f)) <= 1e-6, f
    for f in ("h0", "h1", "ez2", "gms"):
        assert _rel(getattr(got.meshes[0], f), getattr(want.meshes[0], f)) <= 1e-6, f
    assert _rel(got.meshes[0].gms, assemble(train).meshes[0].gms) > 0.05      # the geometry matters
    keys = draw_keys(3, [0, 1])
    spec = ProfileErrorSpec(grade=7)
    e1 = geometry_excitations(train, keys, spec, **VALUES)
    e2 = Simulator(get_train("khk", tip_relief=True, **VALUES), fs_hz=40_000.0, duration_s=0.01).draw_excitations(
        keys, spec)[0]
    tau = jnp.linspace(0.0, 39.9, 1001)
    force = lambda e: jax.vmap(lambda x: x.force(tau))(e)     # noqa: E731
    assert _rel(force(e1), force(e2)) <= 1e-6


def test_bad_traced_geometry():
    train = get_train("khk")
    with pytest.raises(ValueError, match="teeth_pinion: not a traced geometry parameter"):
        with_geometry(assemble(train), train, teeth_pinion=18)
    with pytest.raises(ValueError, match="tip_relief is off"):
        with_geometry(assemble(train), train, tip_relief_depth_um=10.0)
    paper = get_train("khk", gms=GMSOptions(method=gms_method("paper", 500.0)))
    with pytest.raises(ValueError, match="geometry gradients need mode 'smooth'"):
        with_geometry(assemble(paper), paper, module_mm=2.1)


def test_geometry_gradients_through_gms_assembly_and_modes():
    """F(u) = log sum of the squared natural frequencies + log ||C|| (the modal damping
    matrix: the mode shapes) + log mean GMS + log static compression under 10 N m, each parameter at
    nominal x (1 + u): AD = Richardson central differences to 1e-4. The step is 1e-4 (the
    tip relief's 3e-3: F moves only ~1.6e-5 per unit of u there, and the mode shapes'
    round-off, ~1e-14 of ||C||, is 3e-4 of that slope at a 1e-4 step; measured at 1e-3, FD
    was off AD by up to 7.9e-5 with XLA's default CPU emitters and 1.2e-4 with the legacy
    ones (tests/conftest.py), at 3e-3 by at most 2.4e-5 with either, at 3e-2 by 1.5e-5: the
    truncation left after Richardson is below that). The GMS table holds cell
    means (`GMSOptions(sampling="cell")`), which move continuously with the contact
    boundaries; a point-sampled table had a kink every ~1/512 of a mesh, where a boundary
    crossed a sample (tests/test_stiffness.py, `test_cell_table_is_smooth_in_the_geometry`).
    The profile-error force is left out: its piecewise-linear tables (lam grid, phase
    table) have kinks at their own spacing and FD does not converge (AD -1.035629, FD
    -1.033031 at 1e-4, -1.035904 at 2e-5 for the module), though its AD is traced
    through (`geometry_excitations`). (A mean log frequency is no good either: the lowest
    eigenvalues carry ~7e-10 relative round-off, as large as the tip relief's effect on
    them over a 1e-4 step.)"""
    train = get_train("khk", tip_relief=True)
    cfg = train.stages[0].geometry
    names = list(GEOMETRY_PARAMS)
    nom = {k: getattr(cfg, k) for k in names}
    base = assemble(train)

    def feature(u):
        vals = {k: nom[k] * (1.0 + u[i]) for i, k in enumerate(names)}
        s = with_geometry(base, train, **vals)
        m = s.meshes[0]
        F = jnp.zeros(s.n).at[s.brake_dof].set(-jnp.sign(s.speed_ratio[s.brake_dof]) * 10.0)
        x = jnp.linalg.solve(s.K_mean(), F)
        return (jnp.log(jnp.sum(s.modal_omega ** 2)) + jnp.log(jnp.linalg.norm(s.C)) + jnp.log(jnp.mean(m.gms))
                + jnp.log(jnp.abs(m.h0 @ x)))

    g = jax.jit(jax.grad(feature))(jnp.zeros(len(names)))
    f = jax.jit(feature)
    for i, k in enumerate(names):
        e = np.eye(len(names))[i]
        fd = richardson(lambda d: float(f(jnp.asarray(d * e))), 3e-3 if k.startswith("tip_relief") else 1e-4)
        assert float(g[i]) == pytest.approx(fd, rel=1e-4), (k, float(g[i]), fd)
        assert abs(fd) > 1e-5, k                         # every parameter moves the features


def _along(s0, tangent, eps):
    """The system s0 + eps * tangent (the float leaves that the geometry moves)."""
    def move(a, t):
        return a if a is None or t is None else a + eps * t

    dyn, static = eqx.partition(s0, eqx.is_inexact_array)
    moved = jax.tree_util.tree_map(move, dyn, eqx.filter(tangent, eqx.is_inexact_array), is_leaf=lambda x: x is None)
    return eqx.combine(moved, static)


@pytest.mark.parametrize("solver", ["modal", "simulator"])
def test_geometry_gradients_through_the_solver(solver):
    """d RMS / d u of the mesh force (khk with tip relief, ideal gears, 40 rps, 10 N m, 0.01 s
    at 40 kHz after 0.01 s), module, helix angle, face width, pressure angle, tip relief depth
    and length each at nominal x (1 + u), through the GMS, the assembly, the modes and the
    solver: the `ModalSolver` (reverse mode, its custom VJP) or the `Simulator`'s ETDRK4
    (forward mode, as the calibration's solves; the tip relief with this one only).

    The first four: AD = Richardson central differences in u (steps 1e-4 and 5e-5) to 1e-4.
    Measured (`python studies/geometry_gradients.py --solver S --channel mesh_force_0 --configs
    default --points 0 --fd-steps 1e-4,4e-4`): 2e-8 (module) to 5e-5 (pressure angle) apart
    with either solver. Both integrate about the rigid rotation, so the RMS moves by only
    2e-9 to 1e-8 (relative) over geometry steps of 1e-10, ~1e-5 of the difference quotient at
    5e-5; Richardson removes the h^2 truncation (plain central differences at 1e-4 are 1.6e-4
    off for the face width). Integrated in absolute coordinates (the rotations, ~5 rad here, in
    the state), the propagators' round-off had left a 1e-6 noise floor, and AD and FD were
    2e-4 to 3e-2 apart (docs/calibration.md).

    The tip relief moves this RMS by only 3e-4 of it per unit of u, so differences in u stay
    at that floor (steps 0.03-0.2 of the relief: 5e-6 to 3e-4 off on the transmission error's
    RMS, `geometry_gradients.py --params tip_relief_depth_um,tip_relief_length_mm --channel
    dte_0 --fd-steps 3e-2,1e-1,2e-1`). Its
    end-to-end AD is checked as the chain it is: the system's tangent in u (AD through the
    GMS, assembly and modes, = FD in `test_geometry_gradients_through_gms_assembly_and_modes`)
    times the solver's derivative along it, here = Richardson differences along the straight
    line s0 + eps * tangent (steps 1 and 0.5, where the RMS moves 4e-4 of itself and its
    round-off is 2e-10): measured 5.5e-7 (depth) and 6.1e-7 (length) apart with the
    `Simulator`. Checked here with the `Simulator` only (the calibration's solver): the
    `ModalSolver`'s line is a program of its own, 60-70 s more of the suite; measured with it
    (this test with the tip relief's names added) 1.8e-9 and 1.2e-9."""
    import diffrax

    train = get_train("khk", tip_relief=True)
    cfg = train.stages[0].geometry
    names = ["module_mm", "helix_angle_deg", "face_width_mm", "pressure_angle_deg"]
    if solver == "simulator":                       # the calibration's solver (the modal's: docstring)
        names += ["tip_relief_depth_um", "tip_relief_length_mm"]
    nom = {k: getattr(cfg, k) for k in names}
    sim = Simulator(train, fs_hz=40_000.0, duration_s=0.01, settle_s=0.01, channels=("mesh_force_0",),
                    phase="nominal", adjoint=diffrax.ForwardMode())
    modal = ModalSolver(sim) if solver == "modal" else None

    def system(u):
        return with_geometry(sim.system, train, **{k: nom[k] * (1.0 + u[i]) for i, k in enumerate(names)})

    def solve_rms(s):
        if modal is None:
            return jnp.std(sim.with_system(s)(40.0, 10.0)[0])
        return jnp.std(modal.with_system(s)(jnp.array([40.0]), jnp.array([10.0]))[0, 0])

    def rms(u):
        return solve_rms(system(u))

    u0 = jnp.zeros(len(names))
    if modal is None:
        f, g = jax.jit(rms), jax.jit(jax.jacfwd(rms))(u0)
    else:                                           # one program: its value is the FD's function
        vg = jax.jit(jax.value_and_grad(rms))
        f, g = (lambda u: vg(u)[0]), vg(u0)[1]
    assert 1.0 < float(f(u0)) < 4.0                 # N: the mesh force's fluctuation (mean ~266 N)
    line = jax.jit(lambda eps, s0, tangent: solve_rms(_along(s0, tangent, eps)))
    for i, k in enumerate(names):
        e = np.eye(len(names))[i]
        if k.startswith("tip_relief"):
            s0, tangent = eqx.filter_jvp(system, (u0,), (jnp.asarray(e),))
            fd = richardson(lambda d: float(line(d, s0, tangent)), 1.0)
            assert abs(fd) > 3e-4, k                # N per unit of u (measured 5.8e-4, 7.1e-4)
        else:
            fd = richardson(lambda d: float(f(jnp.asarray(d * e))), 1e-4)
            assert abs(fd) > 0.1, k                 # N per unit of u: every parameter moves the RMS
        assert float(g[i]) == pytest.approx(fd, rel=1e-4), (k, float(g[i]), fd)
