"""The time-varying part of the model (paper Eq. 1): drive, brake load and mesh forces.

The system is integrated as y' = L y + N(t, y), y = [x, v] about the rigid rotation (see
`etdrk4.py`); `OdeModel` gives N's generalised force (`g_relative`) and the full vector
field (`rhs`, absolute; `rhs_relative`).
"""
from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp

from ..mesh.excitation_base import PeriodicForce
from .assembly import System
from .speed import LoadProfile, SpeedProfile

__all__ = ["PeriodicForce", "OdeModel", "static_equilibrium", "static_deflection"]   # PeriodicForce: gearjax.mesh.excitation_base's


class OdeModel(eqx.Module):
    """The time-varying part of the model: drive, load and mesh forces.

    speed_hz: input speed [rps], a scalar or a `SpeedProfile` (`speed.py`: n(t), the motor
    angle its integral); load_nm: brake torque [N m], a scalar or a `LoadProfile` (T(t));
    profile time t is the integration time (t = 0 at the start of the settling lead);
    excitations: one per
    mesh, each an `AbstractExcitation` (.force(tau) -> sum_n k_n e_n [N]; None = ideal
    profile), looked up by the mesh phase of the stiffness, or, when its `lookup` is
    "nominal", by the nominal phase of the motor angle (the group's model's convention
    for the error force: `gearjax.mesh.deviations.DeviationConventions`);
    contact_loss: clip the mesh force at 0 when the teeth separate.
    phase: "state" (the mesh phase follows the driver's rotation state: K(x), as the
    paper's model) or "nominal" (it follows the rigid-body rotation of the motor angle:
    a linear time-varying system, smooth in every parameter, for calibration).
    forcing: optional extra generalised force t -> (n,) [N, N m] (test systems).
    """

    system: System
    speed_hz: Any            # scalar [rps] or SpeedProfile
    load_nm: Any             # scalar [N m] or LoadProfile
    excitations: tuple
    contact_loss: bool = eqx.field(static=True, default=False)
    phase: str = eqx.field(static=True, default="state")
    forcing: Any = eqx.field(static=True, default=None)

    def motor_angle(self, t):
        """theta_m(t) = 2 pi int_0^t n_in ds [rad] (notes Sec. 1): 2 pi n_in t at constant
        speed, the profile's closed-form or tabulated integral otherwise."""
        if isinstance(self.speed_hz, SpeedProfile):
            return self.speed_hz.motor_angle_rad(t)
        return 2.0 * jnp.pi * self.speed_hz * t

    def nominal_speed(self, t):
        """n_in(t) [rps]."""
        if isinstance(self.speed_hz, SpeedProfile):
            return self.speed_hz.speed_rps(t)
        return self.speed_hz

    def brake_torque(self, t):
        """T(t) [N m]; a profile's order lines follow the motor's revolutions."""
        if isinstance(self.load_nm, LoadProfile):
            return self.load_nm.torque_nm(t, self.motor_angle(t) / (2.0 * jnp.pi))
        return self.load_nm

    def external(self, t):
        """Motor torque k_in theta_m on the pinion, brake torque opposing its rotation, and,
        with damping_frame "elastic", C v_nominal: the damping then acts on v - v_nominal,
        the velocity relative to the rigid rotation (v_nominal = 2 pi n_in(t) r)."""
        s = self.system
        f = jnp.zeros(s.n)
        f = f.at[s.motor_dof].add(s.motor_k * self.motor_angle(t))
        if s.damping_frame == "elastic":
            f = f + s.C @ (2.0 * jnp.pi * self.nominal_speed(t) * s.speed_ratio)
        return self._with_load(f, t)

    def _with_load(self, f, t):
        """f plus the brake torque, opposing the brake DOF's rotation, and the added forcing."""
        s = self.system
        sign = jnp.sign(s.speed_ratio[s.brake_dof])
        f = f.at[s.brake_dof].add(-sign * self.brake_torque(t))
        return f if self.forcing is None else f + self.forcing(t)

    def excitation(self, j, tau):
        e = self.excitations[j]
        return 0.0 if e is None else e.force(tau)

    def excitation_phase(self, j, tau, t):
        """The phase excitation j is looked up by: the mesh phase tau of the stiffness
        (physical: the deviation belongs to the contact whose stiffness acts), or, for an
        excitation whose `lookup` is "nominal", the nominal phase at time t (as the group's
        model, which looks its error force up by the prescribed input angle while its
        stiffness follows the pinion's state; the two differ by the input shaft's twist)."""
        e = self.excitations[j]
        if e is None or e.lookup != "nominal":
            return tau
        return self.system.meshes[j].nominal_phase(self.motor_angle(t))

    def mesh_forces(self, x, t):
        """Total generalised mesh force and, per mesh, (k_m, delta, F_c)."""
        total = jnp.zeros(self.system.n)
        info = []
        for j, m in enumerate(self.system.meshes):
            tau = m.phase(x) if self.phase == "state" else m.nominal_phase(self.motor_angle(t))
            k = m.stiffness(tau)
            d = m.h0 @ x
            # force density k'(z) (d + z p + e): F = k (d + zb p) + F_e, and, the excitation
            # taken at the load centre, the moment M = zb F + k (E[z^2] - zb^2) p (the fixed
            # centre: zb = 0, E[z^2] = W^2/12, `MeshData.load_centre`)
            zb, e2 = m.load_centre(tau)
            p = m.h1 @ x
            Fe = self.excitation(j, self.excitation_phase(j, tau, t)) + m.force_offset(tau)
            if m.angle is None:
                Fc = k * (d + zb * p) + Fe
                if self.contact_loss:
                    Fc = jnp.maximum(Fc, 0.0)
                total = total - Fc * m.h0 - (zb * Fc + k * (e2 - zb**2) * p) * m.h1
            else:
                # the group's through-face convention: the stiffness acts along the turned
                # line of action hr, the displacement force along the nominal h0
                hr = m.stiffness_direction(tau)
                Fk = k * (hr @ x + zb * p)
                Fc = Fk + Fe
                if self.contact_loss:
                    scale = jnp.where(Fc > 0.0, 1.0, 0.0)
                    Fk, Fe, Fc = Fk * scale, Fe * scale, Fc * scale
                total = total - Fk * hr - Fe * m.h0 - (zb * Fc + k * (e2 - zb**2) * p) * m.h1
            info.append((k, d, Fc))
        return total, info

    # ------------------------------------------------------ about the rigid rotation
    # The integrators carry y~ = y - y_r(t), y_r = [theta_m r, theta_m' r] (r = speed_ratio):
    # the state then stays microns and microradians, where the absolute one grows with the
    # rotation (2 pi n t rad) and the propagators' round-off, acting on it, left a drift
    # (a noise ~1e-6 of an RMS under any change of the modes; docs/calibration.md). Since
    # K0 r = motor_k e_motor and h . r = 0 (assembly), the motor drive and the mean mesh
    # stiffness cancel on y_r exactly and are left out; what y_r leaves is the brake, the
    # inertia of an accelerating rotation (-M r theta_m'') and, in the "absolute" damping
    # frame, the drag -C r theta_m'.

    def motor_rates(self, t):
        """(theta_m', theta_m'') [rad/s, rad/s^2]; theta_m'' is None at a constant speed."""
        if not isinstance(self.speed_hz, SpeedProfile):
            return 2.0 * jnp.pi * self.speed_hz, None
        t = jnp.asarray(t, jnp.float64)
        n, dn = jax.jvp(self.speed_hz.speed_rps, (t,), (jnp.ones_like(t),))
        return 2.0 * jnp.pi * n, 2.0 * jnp.pi * dn

    def rigid_state(self, t):
        """y_r(t) = [theta_m(t) r, theta_m'(t) r] (2n,)."""
        r = self.system.speed_ratio
        return jnp.concatenate([self.motor_angle(t) * r, self.motor_rates(t)[0] * r])

    def absolute_position(self, t, u):
        """x = u + theta_m(t) r (n,): what the mesh forces see."""
        return u + self.motor_angle(t) * self.system.speed_ratio

    def external_relative(self, t):
        """The generalised force left on y~ by the external ones (see above)."""
        s = self.system
        w, dw = self.motor_rates(t)
        f = jnp.zeros(s.n) if dw is None else -(s.mass * s.speed_ratio) * dw
        if s.damping_frame != "elastic":
            f = f - s.C @ (w * s.speed_ratio)
        return self._with_load(f, t)

    def g_relative(self, t, yr, args=None):
        """`g` of the state about the rigid rotation, y~ (2n,): [0, g~] for ETDRK4, with
        L y~ the linear part (the mesh forces see the absolute state y~ + y_r)."""
        n = self.system.n
        u = yr[:n]
        fm, _ = self.mesh_forces(self.absolute_position(t, u), t)
        lin = jnp.zeros(n)
        for m in self.system.meshes:
            lin = lin + m.k_mean * (m.h0 * (m.h0 @ u) + m.ez2 * m.h1 * (m.h1 @ u))
        return jnp.concatenate([jnp.zeros(n), self.external_relative(t) + fm + lin])

    def rhs_relative(self, t, yr, args=None):
        """Full vector field of y~ (for general diffrax solvers)."""
        s = self.system
        n = s.n
        u, du = yr[:n], yr[n:]
        fm, _ = self.mesh_forces(self.absolute_position(t, u), t)
        acc = (self.external_relative(t) + fm - s.K0 @ u - s.C @ du) / s.mass
        return jnp.concatenate([du, acc])

    def acceleration(self, t, yr):
        """Absolute accelerations (n,) from y~: x~'' + r theta_m''."""
        acc = self.rhs_relative(t, yr)[self.system.n:]
        dw = self.motor_rates(t)[1]
        return acc if dw is None else acc + self.system.speed_ratio * dw

    def rhs(self, t, y, args=None):
        """Full first-order vector field y' = f(t, y) (for general diffrax solvers)."""
        n = self.system.n
        x, v = y[:n], y[n:]
        fm, _ = self.mesh_forces(x, t)
        acc = (self.external(t) + fm - self.system.K0 @ x - self.system.C @ v) / self.system.mass
        return jnp.concatenate([v, acc])


def static_deflection(system: System, f_ext, k0, f0):
    """The static solution at mesh phase 0 (paper Eq. 1 without the inertia and damping
    terms): (K0 + sum_j k0_j S_j(0)) x = f_ext - sum_j f0_j (h0_j + zb_j h1_j), S_j the
    mesh's structure matrix, zb_j its load centre. f_ext (n,) [N, N m]: the external
    forces; k0 (J,) [N/m]: each mesh's stiffness at phase 0; f0 (J,) [N]: each mesh's
    displacement force there (profile errors, faults, crowning offset). The one static
    solution of every method (`static_equilibrium`, the modal method's per-draw data)."""
    K = system.K0
    f = f_ext
    tau0 = jnp.asarray(0.0)
    for j, m in enumerate(system.meshes):
        K = K + k0[j] * m.structure(tau0)
        zb, _ = m.load_centre(tau0)
        f = f - f0[j] * (m.h0 + zb * m.h1)
    return jnp.linalg.solve(K, f)


def static_equilibrium(model: OdeModel, t0=0.0):
    """Loaded static deflection at t0, nominal speed: K(tau) x = F(t0) - C v0, with
    v0 = 2 pi n_in(t0) r (a profile's speed and torque at t0); `static_deflection`."""
    s = model.system
    t0 = jnp.asarray(t0, jnp.float64)
    v0 = 2 * jnp.pi * model.nominal_speed(t0) * s.speed_ratio
    tau0 = jnp.asarray(0.0)
    k0 = [m.stiffness(tau0) for m in s.meshes]
    f0 = [model.excitation(j, model.excitation_phase(j, tau0, t0)) + m.force_offset(tau0)
          for j, m in enumerate(s.meshes)]
    return static_deflection(s, model.external(t0) - s.C @ v0, k0, f0), v0
