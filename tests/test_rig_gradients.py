"""Rig stiffnesses as traced parameters (issue 17 item 1, rig class): `with_rig_stiffness`
equals a fresh assembly of the train with that rig, and the vibration's gradient with
respect to the bearing and tilt stiffnesses and the shafts' radius through the assembly, the modes, the
propagators and the ETDRK4 solve equals central finite differences to 1e-4, in forward mode
(`Simulator(adjoint=diffrax.ForwardMode())`, the option's test: 79 s cold against reverse mode's
73 s here; reverse mode through the same solve is checked in test_dynamics and the calibration
tests)."""
import dataclasses

import diffrax

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from _fd import richardson
from gearjax.dynamics.assembly import assemble, with_rig_stiffness
from gearjax.dynamics.simulate import Simulator
from gearjax.mesh.deviations import ProfileErrorSpec
from gearjax.presets import get_train
from gearjax.random import draw_keys


def test_traced_rig_equals_a_fresh_assembly():
    train = get_train("khk")
    kb, kt = 4.0e8, 3.0e7
    got = with_rig_stiffness(assemble(train), train, bearing_stiffness_n_per_m=kb, tilt_stiffness_nm_per_rad=kt)
    rig = train.rig.replace(bearing_stiffness_n_per_m=kb, tilt_stiffness_nm_per_rad=kt)
    want = assemble(dataclasses.replace(train, rig=rig))
    scale = float(jnp.max(jnp.abs(want.K0)))
    assert float(jnp.max(jnp.abs(got.K0 - want.K0))) <= 1e-12 * scale
    np.testing.assert_allclose(np.asarray(got.modal_omega), np.asarray(want.modal_omega), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(got.C), np.asarray(want.C), rtol=1e-6, atol=1e-6 * float(jnp.max(jnp.abs(want.C))))
    # the stiffnesses matter: the bearing modes moved by more than 10 %
    base = assemble(train)
    assert float(jnp.max(jnp.abs(got.modal_omega / base.modal_omega - 1.0))) > 0.1
    with pytest.raises(ValueError, match="brake_inertia_kgm2: not a bearing stiffness or shaft dimension"):
        with_rig_stiffness(base, train, brake_inertia_kgm2=1e-3)
    got = with_rig_stiffness(base, train, shaft_radius_mm=12.0, shaft_length_out_mm=500.0)
    want = assemble(dataclasses.replace(train, rig=train.rig.replace(shaft_radius_mm=12.0, shaft_length_out_mm=500.0)))
    assert float(jnp.max(jnp.abs(got.K0 - want.K0))) <= 1e-12 * float(jnp.max(jnp.abs(want.K0)))
    assert float(got.motor_k) == pytest.approx(float(want.motor_k), rel=1e-12)
    assert float(got.motor_k) > 2.0 * float(base.motor_k)           # (12/10)^4 = 2.07


def test_gradients_in_bearing_and_tilt_stiffness_match_finite_differences():
    """d RMS / d log k (bearing, tilt) and d RMS / d log r (the shafts' radius: their
    torsional stiffness and the motor spring) of the vertical acceleration, 2 draws of DIN 7 on
    khk (helical: the mesh force's axial part tilts the wheels, so the tilt stiffness
    matters; on a spur pair, loaded evenly over the face, it does not), through
    `Simulator.with_system` (propagators recomputed per value). The tilt stiffness is
    taken at 3e6 N m/rad, where the tilt modes lie in the mesh band (about 0.2 relative
    change of RMS per unit of log k): at the rig's 1e8 the vertical RMS moves 1.2e-4 per
    unit of log k, and its gradient (AD -3.087e-4, FD -3.080e-4) sits at the solver's
    round-off floor (~3e-7 of the RMS), below what a 1e-4 comparison can resolve."""
    train = get_train("khk")
    sim = Simulator(train, fs_hz=40_000.0, duration_s=0.01, settle_s=0.01, channels=("vertical",), phase="nominal",
                    adjoint=diffrax.ForwardMode())
    exc = sim.draw_excitations(draw_keys(3, np.arange(2)), ProfileErrorSpec(grade=7))
    kb0, kt0 = train.rig.bearing_stiffness_n_per_m, 3e6

    r0 = train.rig.shaft_radius_mm

    def rms(log_kb, log_kt, log_r):
        system = with_rig_stiffness(sim.system, train, bearing_stiffness_n_per_m=kb0 * jnp.exp(log_kb),
                                    tilt_stiffness_nm_per_rad=kt0 * jnp.exp(log_kt),
                                    shaft_radius_mm=r0 * jnp.exp(log_r))
        s = sim.with_system(system)
        y = jax.vmap(lambda e: s(40.0, 10.0, e))(exc)[:, 0]
        return jnp.mean(jnp.std(y, axis=-1))

    # one compiled program for the values and the three directional derivatives (FD needs the same rounding)
    vg = jax.jit(lambda a: jax.vmap(lambda t: jax.jvp(lambda x: rms(*x), (a,), (t,)))(jnp.eye(3)))
    f = lambda *a: vg(jnp.asarray(a, jnp.float64))[0][0]      # noqa: E731
    grads = vg(jnp.zeros(3))[1]
    for i, g in enumerate(grads):
        fd = richardson(lambda d: f(*(d if j == i else 0.0 for j in range(3))), 2e-3)
        assert float(g) == pytest.approx(float(fd), rel=1e-4), i
        assert abs(float(g)) > 1e-3 * float(f(0.0, 0.0, 0.0)), i     # each matters to the vertical acceleration
