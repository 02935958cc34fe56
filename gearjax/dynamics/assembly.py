"""The lumped dynamic model (paper Eq. 1, M x'' + C x' + K(x) x = F_ex), assembled from
elements: rigid wheels, bearings, torsional shafts, a motor, a brake and meshes.

DOF order: `train.py`.

Mesh projection (the group's spur model's, arXiv:2410.05073, generalised to helical gears): the mesh compression along the
contact normal at axial position z of the face is delta(z) = h0 . x + z h1 . x with
    h0 = cos(b_b)[sin(a)(x_g - x_p) + cos(a)(y_g - y_p) + R_bg th_g + R_bp th_p]
         + sin(b_b)[(z_g - z_p) + R_pg psi_g + R_pp psi_p]
    h1 = cos(b_b)[-cos(a)(phi_g - phi_p) + sin(a)(psi_g - psi_p)]
a = transverse pressure angle, b_b = base helix angle (the contact normal lies in the
plane of action, inclined at b_b to the transverse plane; so, unlike the group's code,
the z-dependent tilt terms carry cos(b_b) too). The driven wheel turns the other way
(theta_g = -(z_p/z_g) theta_p), which makes delta vanish for rigid kinematics. The
axial and tilt terms use the pitch point as the representative contact point. The
load is spread over the whole face width (E[z] = 0, E[z^2] = W^2/12), as in the
group's model; for helical gears with eps_beta >= 1 the contact lines always span it.
`assemble(..., load_centre="moving")` instead tabulates E_k[z](tau), E_k[z^2](tau), the
stiffness-weighted moments of the contact lines (and faulted slices) over the face: the
resultant then acts at the load centre (`OdeModel.mesh_forces`, docs/faults.md).

Contact force F_c = k_m(tau) (delta + e): e is the combined profile deviation
(positive = excess material), as in the group's model. The generalised mesh force is
-F_c h0 (and the tilting couple -k_m E[z^2] (h1 . x) h1).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _checks
from ..mesh.crowning import CrownedMesh, crowned_mesh, loaded_mesh
from ..mesh.gms import gms_cycle
from ..mesh.stiffness import default_n_pairs, load_moments_cycle, n_slices_for, stiffness_table
from .._interp import periodic_interp
from .train import WHEEL_DOFS, RigConfig, TrainConfig

__all__ = ["System", "MeshData", "assemble", "natural_frequencies", "modal_basis", "with_damping",
           "with_rig_stiffness", "bearing_patterns", "BEARING_STIFFNESSES", "shaft_stiffnesses", "shaft_patterns",
           "SHAFT_DIMENSIONS"]


class MeshData(eqx.Module):
    """Runtime data of one mesh: projection vectors, GMS table over one mesh period,
    the DOF whose rotation sets the mesh phase, and the teeth of its driver."""

    h0: jnp.ndarray           # (n,)
    h1: jnp.ndarray           # (n,)
    ez2: jnp.ndarray          # E[z^2] over the loaded width [m^2]
    gms: jnp.ndarray          # (n_phase,) [N/m] over one mesh period, from engagement
    phase_dof: int = eqx.field(static=True)
    teeth_driver: float = eqx.field(static=True)
    teeth_driven: float = eqx.field(static=True)
    phase_sign: float = eqx.field(static=True, default=1.0)   # driver's sense of rotation
    speed_ratio: float = eqx.field(static=True, default=1.0)  # |driver speed| / input speed
    force_per_nm: jax.Array = 0.0  # static mesh force per N m of brake torque [N] (a leaf: rig variants stack)
    crown: Optional[CrownedMesh] = None      # crowned meshes: the loaded GMS is solved per load
    offset: Optional[jnp.ndarray] = None     # (n_phase,) loaded-contact force offset e_c [N] (crowning)
    k_lin: Optional[jnp.ndarray] = None      # mean stiffness of the linear split, when gms is a loaded table
    n_periods: int = eqx.field(static=True, default=1)   # mesh periods the gms table spans (faults: > 1)
    zbar: Optional[jnp.ndarray] = None       # moving load centre: (len(gms),) E_k[z](tau) [m] on the gms grid
    ez2_table: Optional[jnp.ndarray] = None  # moving load centre: (len(gms),) E_k[z^2](tau) [m^2]
    # the group's through-face convention (`faults.bgu_line_of_action`): the turn [rad] of the
    # stiffness's line of action on the gms grid, the x and y parts (2, n) of h0, alpha_t [rad]
    angle: Optional[jnp.ndarray] = None
    h0_xy: Optional[jnp.ndarray] = None
    alpha: Optional[jnp.ndarray] = None

    @property
    def k_mean(self):
        """Mean stiffness [N/m] in the linear operator (the unloaded GMS's mean)."""
        return jnp.mean(self.gms) if self.k_lin is None else self.k_lin

    def force_offset(self, tau):
        """Loaded-contact force offset e_c(tau) [N] (0 without crowning)."""
        if self.offset is None:
            return 0.0
        return periodic_interp(self.offset, jnp.mod(tau, 1.0) * self.offset.shape[-1])

    def at_load(self, load_nm) -> "MeshData":
        """This mesh under the static brake torque load_nm [N m] (traceable): a crowned mesh
        gets its loaded GMS and force offset (`gearjax.mesh.crowning`); others are unchanged."""
        if self.crown is None:
            return self
        k_l, e_c = loaded_mesh(self.crown, self.force_per_nm * load_nm, self.gms)
        return eqx.tree_at(lambda m: (m.gms, m.offset, m.k_lin), self, (k_l, e_c, jnp.mean(self.gms)),
                           is_leaf=lambda x: x is None)

    def phase(self, x):
        """Mesh phase tau (mesh periods since a pair engaged) from the driver's rotation
        state [rad] (counted in its sense of rotation)."""
        return self.phase_sign * x[..., self.phase_dof] * self.teeth_driver / (2.0 * jnp.pi)

    def nominal_phase(self, motor_angle):
        """Mesh phase of the rigid-body rotation for the motor angle [rad]."""
        return self.speed_ratio * motor_angle * self.teeth_driver / (2.0 * jnp.pi)

    def stiffness(self, tau):
        """k_m(tau) [N/m]: periodic linear interpolation of the GMS table (over n_periods
        mesh periods: a faulted tooth's table, `gearjax.mesh.faults.faulty_gms`)."""
        if self.n_periods == 1:
            return periodic_interp(self.gms, jnp.mod(tau, 1.0) * self.gms.shape[-1])
        return periodic_interp(self.gms, jnp.mod(tau, float(self.n_periods)) * (self.gms.shape[-1] / self.n_periods))

    def stiffness_direction(self, tau):
        """h0 of the mesh stiffness at phase tau: h0 itself, or with a turned line of action
        (`angle`: the x parts scale by sin(alpha + d) / sin(alpha), the y parts by
        cos(alpha + d) / cos(alpha), as the group's model's `calcGeomZIndepCoeffs` at
        alpha + d)."""
        if self.angle is None:
            return self.h0
        n = self.gms.shape[-1]
        d = periodic_interp(self.angle, jnp.mod(tau, float(self.n_periods)) * (n / self.n_periods))
        a = self.alpha
        return (self.h0 + self.h0_xy[0] * (jnp.sin(a + d) / jnp.sin(a) - 1.0)
                + self.h0_xy[1] * (jnp.cos(a + d) / jnp.cos(a) - 1.0))

    @property
    def moving_load_centre(self) -> bool:
        return self.zbar is not None

    def load_centre(self, tau):
        """(E_k[z], E_k[z^2]) at mesh phase tau [m, m^2]: the stiffness-weighted axial moments
        of the contact (`gearjax.mesh.stiffness.load_moments`), on the gms table's grid; the
        fixed (0, ez2) without a moving load centre."""
        if self.zbar is None:
            return 0.0, self.ez2
        n = self.gms.shape[-1]
        u = jnp.mod(tau, float(self.n_periods)) * (n / self.n_periods)
        return periodic_interp(self.zbar, u), periodic_interp(self.ez2_table, u)

    def structure(self, tau=None):
        """H = h0 h0^T + E[z^2] h1 h1^T (the mesh stiffness per unit k_m); with a moving load
        centre at phase tau: + E[z] (h0 h1^T + h1 h0^T), E[z^2] at tau."""
        if tau is None or self.zbar is None:
            return jnp.outer(self.h0, self.h0) + self.ez2 * jnp.outer(self.h1, self.h1)
        zb, e2 = self.load_centre(tau)
        c = jnp.outer(self.h0, self.h1)
        return jnp.outer(self.h0, self.h0) + zb * (c + c.T) + e2 * jnp.outer(self.h1, self.h1)


class System(eqx.Module):
    """Assembled runtime system: mass (diagonal), constant stiffness, damping, meshes,
    motor and brake. All arrays float64, SI units."""

    mass: jnp.ndarray          # (n,) diagonal of M
    K0: jnp.ndarray            # (n, n) structural stiffness (bearings, shafts, motor spring)
    C: jnp.ndarray             # (n, n) damping
    meshes: tuple              # of MeshData
    motor_dof: int = eqx.field(static=True)
    motor_k: jnp.ndarray = None      # input-shaft torsional stiffness [N m/rad]
    brake_dof: int = eqx.field(static=True, default=-1)
    dof_names: tuple = eqx.field(static=True, default=())
    wheel_names: tuple = eqx.field(static=True, default=())
    speed_ratio: jnp.ndarray = None  # (n,) rigid-body speed per unit input speed (rotations)
    modal_omega: jnp.ndarray = None  # (n,) natural angular frequencies of (K_mean, M) [rad/s]
    modal_phi: jnp.ndarray = None    # (n, n) mass-normalised mode shapes (columns)
    modal_c: jnp.ndarray = None      # (n,) modal damping 2 zeta_i w_i [1/s] (C = M Phi diag(c) Phi^T M)
    damping_frame: str = eqx.field(static=True, default="elastic")   # RigConfig.damping_frame

    @property
    def n(self):
        return self.mass.shape[-1]

    def at_load(self, load_nm) -> "System":
        """The system under the static brake torque load_nm [N m] (crowned meshes' loaded GMS)."""
        if all(m.crown is None for m in self.meshes):
            return self
        return eqx.tree_at(lambda s: s.meshes, self, tuple(m.at_load(load_nm) for m in self.meshes))

    def K_mean(self):
        """Cycle-averaged stiffness matrix (used for modal damping and frequencies)."""
        K = self.K0
        for m in self.meshes:
            K = K + m.k_mean * m.structure()
        return K


def _torsion_k(radius_m, length_m, G):
    """Torsional shaft stiffness k_t = pi r^4 G / (2 L)."""
    return math.pi * radius_m**4 * G / (2.0 * length_m)


def natural_frequencies(M, K):
    """Natural frequencies [Hz] and mass-normalised mode shapes of (K, M)."""
    w, Phi = modal_basis(M, K)
    return w / (2 * jnp.pi), Phi


def mesh_vectors(names, p: str, g: str, pair, sense: float = 1.0):
    """h0, h1 (module docstring) for driver p and driven g of a runtime `GearPair`
    (traceable in its geometry).

    sense = -1: the driver turns the other way (second stage of a two-stage train). The
    mesh is then the mirror image across the line of centres (y, theta and phi change
    sign) with the same helix hand (so the axial thrust reverses: the sin(b_b) terms
    change sign): the compression stays positive under load."""
    a, bb = pair.alpha_t, pair.beta_b
    wp, wg = pair.wheel("pinion"), pair.wheel("gear")
    cb, sb, ca, sa = jnp.cos(bb), jnp.sin(bb), jnp.cos(a), jnp.sin(a)
    m = -1.0 if sense < 0 else 1.0            # the mirrored entries
    h0 = {("x", g): cb * sa, ("x", p): -cb * sa, ("y", g): m * cb * ca, ("y", p): -m * cb * ca,
          ("theta", g): m * cb * wg.r_base, ("theta", p): m * cb * wp.r_base, ("z", g): m * sb, ("z", p): -m * sb,
          ("psi", g): m * sb * wg.r_pitch, ("psi", p): m * sb * wp.r_pitch}
    h1 = {("phi", g): -m * cb * ca, ("phi", p): m * cb * ca, ("psi", g): cb * sa, ("psi", p): -cb * sa}

    def vec(entries):
        idx = np.array([names.index(f"{d}_{w}") for d, w in entries])
        return jnp.zeros(len(names), jnp.float64).at[idx].add(jnp.stack([jnp.asarray(v, jnp.float64)
                                                                          for v in entries.values()]))
    return vec(h0), vec(h1)


def assemble(train: TrainConfig, n_phase: int = 512, zeta=None, faults=None, load_centre: str = "fixed") -> System:
    """Assemble M, K0, C and the meshes of a train (validated configs in, pytree out).

    zeta overrides the rig's modal damping ratio (traceable: scalar or (n,) array).
    faults: None, or one sequence of tooth faults per stage (`gearjax.mesh.faults`): a
    faulted stage's GMS table spans the fault period (n_periods mesh periods, n_phase
    points each); healthy stages keep their one-period table.
    load_centre: "fixed" (the load spread over the whole face: E[z] = 0, E[z^2] = W^2/12,
    the group's model) or "moving" (E[z] and E[z^2] of the contact's stiffness at each
    phase, `gearjax.mesh.stiffness.load_moments`, faults included: the resultant's tilting
    moment follows the contact lines across the face; helical pairs; not with crowning).
    """
    _checks.choice("load_centre", load_centre, ("fixed", "moving"))
    faults = stage_faults(train, faults)
    if load_centre == "moving":
        for st in train.stages:
            if st.geometry.crowning_um > 0:
                raise ValueError("load_centre = 'moving' is not supported on a crowned pair (crowning_um > 0)")
    rig = train.rig
    names = train.dof_names
    n = len(names)
    mass = np.zeros(n)
    K0 = np.zeros((n, n))
    ix = lambda d, w: names.index(f"{d}_{w}")
    # --- wheels (rigid discs) and their bearings
    wheel_props = {}
    for (p, g), st in zip(train.mesh_wheels(), train.stages):
        pair = st.geometry.to_runtime()
        wheel_props[p] = pair.wheel("pinion")
        wheel_props[g] = pair.wheel("gear")
    for w in train.wheel_names:
        wp = wheel_props[w]
        m, J, I = float(wp.mass), float(wp.polar_inertia), float(wp.tilt_inertia)
        for d, v in zip(WHEEL_DOFS, (m, m, m, J, I, I)):
            mass[ix(d, w)] = v
    pats = bearing_patterns(train)
    for name in BEARING_STIFFNESSES:
        K0 += getattr(rig, name) * pats[name]
    bdof = names.index("theta_brake")
    mass[bdof] = rig.brake_inertia_kgm2
    # --- shafts (the motor spring to the prescribed motor angle, output shaft to the brake,
    # the intermediate shaft)
    ks, sp = shaft_stiffnesses(train), shaft_patterns(train)
    for name in sp:
        K0 += ks[name] * sp[name]
    k_in = ks["in"]
    pin = ix("theta", train.input_wheel)
    out = ix("theta", train.output_wheel)
    # --- rigid-body speed ratios (rotation DOFs)
    ratio = np.zeros(n)
    w = 1.0
    ratio[pin] = w
    for (p, g), st in zip(train.mesh_wheels(), train.stages):
        w = ratio[ix("theta", p)]
        ratio[ix("theta", g)] = -w * st.geometry.teeth_pinion / st.geometry.teeth_gear
        if len(train.stages) == 2 and g == "intermediate_gear":
            ratio[ix("theta", "intermediate_pinion")] = ratio[ix("theta", g)]
    ratio[bdof] = ratio[out]
    # --- meshes
    meshes = []
    for (p, g), st in zip(train.mesh_wheels(), train.stages):
        sense = float(np.sign(ratio[ix("theta", p)]))        # the driver's sense of rotation
        h0, h1 = mesh_vectors(names, p, g, st.geometry.to_runtime(), sense)
        n_periods = 1
        zbar = ez2_t = None
        turn = dict(angle=None, h0_xy=None, alpha=None)
        if faults[len(meshes)]:
            from ..mesh.faults import faulty_gms

            fg = faulty_gms(st.geometry, faults[len(meshes)], st.gms, n_phase, moments=load_centre == "moving")
            gms, n_periods = fg.gms, fg.n_periods
            if fg.angle is not None:     # the group's through-face convention: a turning line of action
                part = lambda d: np.where(np.array([nm.startswith(d + "_") for nm in names]), np.asarray(h0), 0.0)
                turn = dict(angle=jnp.asarray(fg.angle), h0_xy=jnp.asarray(np.stack([part("x"), part("y")])),
                            alpha=jnp.asarray(float(st.geometry.to_runtime().alpha_t)))
            if load_centre == "moving":
                m1, ez2_t = fg.m1, fg.m2
        else:
            opts = st.gms.at_points() if st.geometry.crowning_um > 0 else st.gms     # crowned: solved at points
            _, gms = gms_cycle(st.geometry.replace(crowning_um=0.0), opts, n_phase)     # unloaded GMS
            if load_centre == "moving":
                _, m1, ez2_t = load_moments_cycle(st.geometry, st.gms, n_phase)
        if load_centre == "moving":
            # u = z_lead - W/2 runs from the face end that enters contact first; that end lies
            # opposite the driven wheel's axial thrust (-F_c h0[z_g] = -m sin(b_b) F_c), so
            # z = -m u in the frame of h1 (module doc)
            zbar = jnp.asarray(-sense * m1)
            ez2_t = jnp.asarray(ez2_t)
        crown = None
        if st.geometry.crowning_um > 0:
            pair = st.geometry.to_runtime()
            crown = crowned_mesh(pair, stiffness_table(pair, st.gms), st.gms,
                                 default_n_pairs(float(pair.eps_gamma)) + 1, n_slices_for(st.geometry, st.gms))
        meshes.append(MeshData(h0=jnp.asarray(h0), h1=jnp.asarray(h1), crown=crown,
                               ez2=jnp.asarray((st.geometry.face_width_mm * 1e-3) ** 2 / 12.0),
                               gms=jnp.asarray(gms), phase_dof=ix("theta", p),
                               teeth_driver=float(st.geometry.teeth_pinion),
                               teeth_driven=float(st.geometry.teeth_gear),
                               phase_sign=sense,
                               speed_ratio=float(abs(ratio[ix("theta", p)])), n_periods=n_periods,
                               zbar=zbar, ez2_table=ez2_t, **turn))
    meshes = _with_static_forces(meshes, K0, pin, bdof, ratio)
    sys_ = System(mass=jnp.asarray(mass), K0=jnp.asarray(K0), C=jnp.zeros((n, n)),
                  meshes=tuple(meshes), motor_dof=pin, motor_k=jnp.asarray(k_in), brake_dof=bdof,
                  dof_names=names, wheel_names=train.wheel_names, speed_ratio=jnp.asarray(ratio))
    return with_damping(sys_, rig, zeta)


#: the rig's bearing stiffnesses, on which K0 depends linearly (`bearing_patterns`)
BEARING_STIFFNESSES = ("bearing_stiffness_n_per_m", "tilt_stiffness_nm_per_rad")


def bearing_patterns(train: TrainConfig) -> dict:
    """K0 per unit of each bearing stiffness (n, n): every wheel's bearing holds x, y, z
    (`bearing_stiffness_n_per_m` [N/m]) and the tilts phi, psi (`tilt_stiffness_nm_per_rad`
    [N m/rad]), so K0 = K_shafts + k_b P_b + k_t P_t."""
    names = train.dof_names
    out = {k: np.zeros((len(names), len(names))) for k in BEARING_STIFFNESSES}
    for w in train.wheel_names:
        for k, dofs in zip(BEARING_STIFFNESSES, (("x", "y", "z"), ("phi", "psi"))):
            for d in dofs:
                i = names.index(f"{d}_{w}")
                out[k][i, i] = 1.0
    return out


#: the rig's shaft dimensions, which set the torsional shaft stiffnesses (`shaft_stiffnesses`)
SHAFT_DIMENSIONS = ("shaft_radius_mm", "shaft_length_in_mm", "shaft_length_out_mm", "shaft_length_mid_mm")


def shaft_stiffnesses(train: TrainConfig, **dims) -> dict:
    """Torsional stiffnesses [N m/rad] of the input ("in": the motor spring), output
    ("out": to the brake) and, in a two-stage train, intermediate ("mid") shafts:
    k = pi r^4 G / (2 L) (solid circular shaft), G of the first stage's material; dims
    override the rig's `SHAFT_DIMENSIONS` [mm] (traceable)."""
    rig, g0 = train.rig, train.stages[0].geometry
    G = g0.youngs_modulus_gpa * 1e9 / (2 * (1 + g0.poisson_ratio))
    d = {k: dims.get(k, getattr(rig, k)) for k in SHAFT_DIMENSIONS}
    r = d["shaft_radius_mm"] * 1e-3
    out = {"in": _torsion_k(r, d["shaft_length_in_mm"] * 1e-3, G), "out": _torsion_k(r, d["shaft_length_out_mm"] * 1e-3, G)}
    if len(train.stages) == 2:
        out["mid"] = _torsion_k(r, d["shaft_length_mid_mm"] * 1e-3, G)
    return out


def shaft_patterns(train: TrainConfig) -> dict:
    """K0 per unit of each shaft stiffness (n, n): "in" grounds the input wheel's rotation
    (the motor side is prescribed), "out" joins the output wheel to the brake, "mid" the
    intermediate gear to the intermediate pinion."""
    names = train.dof_names
    ix = lambda w: names.index(f"theta_{w}") if w != "brake" else names.index("theta_brake")  # noqa: E731
    n = len(names)
    out = {"in": np.zeros((n, n))}
    out["in"][ix(train.input_wheel), ix(train.input_wheel)] = 1.0
    pairs = {"out": (train.output_wheel, "brake")}
    if len(train.stages) == 2:
        pairs["mid"] = ("intermediate_gear", "intermediate_pinion")
    for k, (a, b) in pairs.items():
        P = np.zeros((n, n))
        i, j = ix(a), ix(b)
        P[i, i] = P[j, j] = 1.0
        P[i, j] = P[j, i] = -1.0
        out[k] = P
    return out


def with_rig_stiffness(system: System, train: TrainConfig, zeta=None, **stiffness) -> System:
    """The assembled `system` of `train` with other bearing stiffnesses or shaft dimensions
    (traceable: exact gradients): K0 + sum_k (s_k - rig's s_k) P_k (K0 is linear in the
    bearing stiffnesses, `bearing_patterns`, and in the shafts' torsional stiffnesses,
    `shaft_stiffnesses` / `shaft_patterns`; the motor spring `motor_k` follows the input
    shaft's), then the modes and the damping recomputed (`with_damping` with the rig's
    damping, or zeta). stiffness: `bearing_stiffness_n_per_m` [N/m],
    `tilt_stiffness_nm_per_rad` [N m/rad], and the `SHAFT_DIMENSIONS` [mm]. Crowned
    meshes are refused (their static force per N m depends on K0 and is a host value)."""
    for k in stiffness:
        if k not in BEARING_STIFFNESSES + SHAFT_DIMENSIONS:
            raise ValueError(f"{k}: not a bearing stiffness or shaft dimension; valid: "
                             f"{', '.join(BEARING_STIFFNESSES + SHAFT_DIMENSIONS)}")
    if any(m.crown is not None for m in system.meshes):
        raise ValueError("with_rig_stiffness: a crowned mesh's loaded GMS depends on K0 on the host; "
                         "assemble the train with its RigConfig instead")
    pats = bearing_patterns(train)
    K0 = system.K0
    for k, v in stiffness.items():
        if k in BEARING_STIFFNESSES:
            K0 = K0 + (jnp.asarray(v, jnp.float64) - getattr(train.rig, k)) * jnp.asarray(pats[k])
    motor_k = system.motor_k
    dims = {k: jnp.asarray(v, jnp.float64) for k, v in stiffness.items() if k in SHAFT_DIMENSIONS}
    if dims:
        k0, k1, sp = shaft_stiffnesses(train), shaft_stiffnesses(train, **dims), shaft_patterns(train)
        for name in sp:
            K0 = K0 + (k1[name] - k0[name]) * jnp.asarray(sp[name])
        motor_k = k1["in"]
    system = eqx.tree_at(lambda s: (s.K0, s.motor_k), system, (K0, motor_k))
    return with_damping(system, train.rig, zeta)


def stage_faults(train: TrainConfig, faults) -> tuple:
    """One validated tuple of faults per stage (a flat sequence: the first stage's)."""
    n = len(train.stages)
    if faults is None:
        return ((),) * n
    faults = tuple(faults) if isinstance(faults, (list, tuple)) else (faults,)
    per_stage = all(isinstance(f, (list, tuple)) for f in faults) and len(faults) > 0
    if not per_stage:
        faults = (faults,) + ((),) * (n - 1)
    if len(faults) != n:
        raise ValueError(f"faults: {len(faults)} stage lists given, the train has {n} stage(s)")
    from ..mesh.faults import check_faults

    out = []
    for st, fs in zip(train.stages, faults):
        fs = check_faults(st.geometry, tuple(fs))
        if fs and st.geometry.crowning_um > 0:
            raise ValueError("faults on a crowned stage (crowning_um > 0) are not supported")
        out.append(fs)
    return tuple(out)


def _with_static_forces(meshes, K0, motor_dof, brake_dof, ratio):
    """Set each mesh's static force per N m of brake torque: the mean-stiffness static
    deflection under a unit brake torque (motor angle held), projected on the mesh."""
    K = np.asarray(K0).copy()
    for m in meshes:
        h0, h1 = np.asarray(m.h0), np.asarray(m.h1)
        K += float(m.k_mean) * (np.outer(h0, h0) + float(m.ez2) * np.outer(h1, h1))
    f = np.zeros(K.shape[0])
    f[brake_dof] = -np.sign(ratio[brake_dof])
    x = np.linalg.solve(K, f)
    # an array, not a Python float: a float leaf is static under eqx.filter_jit (a recompile per value)
    return [dataclasses.replace(m, force_per_nm=jnp.asarray(float(m.k_mean) * (np.asarray(m.h0) @ x), jnp.float64))
            for m in meshes]


def modal_basis(M, K):
    """(w, Phi): natural angular frequencies [rad/s] and mass-normalised modes of (K, M)."""
    Mi = 1.0 / jnp.sqrt(M)
    A = Mi[:, None] * K * Mi[None, :]
    w2, V = jnp.linalg.eigh(0.5 * (A + A.T))
    return jnp.sqrt(jnp.clip(w2, 0.0, None)), Mi[:, None] * V


def with_damping(system: System, rig: RigConfig, zeta=None) -> System:
    """Set C: modal (ratio per mode, from the cycle-averaged K with M, as the reference)
    or Rayleigh (alpha M + beta K_mean); both are diagonal in the modes of (K_mean, M),
    which are stored for the exact modal propagators. Differentiable in zeta / alpha /
    beta (the modes themselves do not depend on them)."""
    Km = system.K_mean()
    w, Phi = modal_basis(system.mass, Km)
    w = jax.lax.stop_gradient(w) if zeta is not None else w
    if rig.damping == "modal":
        z = jnp.broadcast_to(jnp.asarray(rig.zeta if zeta is None else zeta, dtype=jnp.float64), w.shape)
        c = 2.0 * z * w
    else:
        c = rig.rayleigh_alpha + rig.rayleigh_beta * w**2
    MPhi = system.mass[:, None] * Phi
    C = (MPhi * c) @ MPhi.T
    system = eqx.tree_at(lambda s: (s.C, s.modal_omega, s.modal_phi, s.modal_c), system, (C, w, Phi, c),
                         is_leaf=lambda x: x is None)
    return dataclasses.replace(system, damping_frame=rig.damping_frame)
