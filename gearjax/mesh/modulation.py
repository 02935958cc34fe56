"""Shaft-order modulation of the mesh: eccentricity (runout) and pitch deviations.

Both enter as displacement excitations of the mesh, like the profile deviations
(`gearjax.mesh.excitation`): the contact force is k_m delta + F_ex with F_ex [N] the
stiffness-weighted extra compression; they are added to the profile-error excitation
of each stage (`SumExcitation`) and passed to `Simulator.simulate(excitations=...)`.
docs/modulation.md has the models and their measured agreement with the group's model.

**Eccentricity / runout** (`Eccentricity`): wheel w's geometric centre is offset from
its axis of rotation by e_w, in a direction that turns with the wheel, at angle
theta_w + phi_w from the x axis (theta_w = 2 pi x the wheel's nominal revolutions since
t = 0). The offset u_w = e_w (cos, sin)(theta_w + phi_w) changes the mesh compression by
its projection on the mesh's line of action, delta_e = h0 . u (h0: the mesh's
projection vector, `gearjax.dynamics.assembly`), so

    F_ecc(tau) = k_m(tau) delta_e(tau),
    spur stage: delta_e = e_g sin(alpha + theta_g + phi_g) - e_p sin(alpha + theta_p + phi_p)

(helical: times cos(beta_b), alpha the transverse pressure angle). This is the group's
spur model's eccentricity term, e (sin(alpha + theta_out) - sin(alpha + theta_in)) x GMS
(`../shared/reference/bgu-spur/README.md`, case `s17_38_eccentricity20um`), with a phase
per wheel. As there, both wheel angles count positive revolutions (the gear's true
sense is opposite; that only mirrors the phases of the gear's sidebands, not their
amplitudes). In the mesh phase tau (mesh periods) theta_w = 2 pi tau / z_w, so the force
is periodic over the hunting period lcm(z_p, z_g) meshes, as the profile errors'.
Eccentricity of a wheel on a spinning shaft is also the radial runout F_r / 2 of ISO
1328-2 (the runout test measures twice the eccentricity).

**Pitch deviations** (`PitchErrorSpec`, ISO 1328-1:2013): tooth k of a wheel stands
P_k [m] ahead of its nominal position along the base circle (a cumulative pitch
deviation); the single pitch deviation of tooth k is P_k - P_(k-1). While tooth k is in
contact the pair is compressed by P_k extra: a profile deviation that is constant over
the tooth (`ToothDeviations` with constant columns, `gearjax.mesh.excitation`'s force
path). Draws (per draw, per tooth, from a key): single pitch deviations
s_k = f_pt u_k, u_k ~ U(-1, 1) less their mean (the pitches close the circle), divided by
max(1, max |u_k|) so that |s_k| <= f_pt; P = cumsum(s) minus its mean; when the range of P (the total cumulative pitch deviation
F_p of the draw) exceeds F_pT the draw is scaled down to F_pT. The result is
homogeneous of degree one in (f_pt, F_pT): a class with both tolerances s times larger
gives s times the same deviations. Tolerances by flank tolerance class A (1..11),
ISO 1328-1:2013 Sec. 5.3, Eqs. (5) and (6), d and m_n in mm, result in um:

    f_pT = (0.001 d + 0.4 m_n + 5) sqrt(2)^(A - 5),
    F_pT = (0.002 d + 0.55 sqrt(d) + 0.7 m_n + 12) sqrt(2)^(A - 5),

rounded as the standard rounds (`tolerances.iso_round`).
"""
from __future__ import annotations

import dataclasses
import math
import typing
from typing import Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _checks
from .._interp import periodic_interp
from .excitation_base import AbstractExcitation, SumExcitation, combine

__all__ = ["Eccentricity", "EccentricityForce", "SumExcitation", "PitchErrorSpec", "pitch_tolerances",
           "draw_pitch_deviations", "pitch_excitation", "combine_excitations", "stage_lookup", "PITCH_STREAM",
           "eccentricity_displacement"]

#: fold-in tag of the pitch-deviation stream (distinct from train-stage indices)
PITCH_STREAM = 0x70697463

_MAX_ECC_UM = 1000.0


# ---------------------------------------------------------------------- eccentricity
@dataclasses.dataclass(frozen=True)
class Eccentricity:
    """Eccentricity of the two wheels of one mesh: amplitudes [um] in [0, 1000] and
    phases [deg] in [-360, 360] (the offset's direction at t = 0, from the x axis)."""

    pinion_eccentricity_um: float = 0.0
    gear_eccentricity_um: float = 0.0
    pinion_phase_deg: float = 0.0
    gear_phase_deg: float = 0.0

    def __post_init__(self):
        for name in ("pinion_eccentricity_um", "gear_eccentricity_um"):
            object.__setattr__(self, name, _checks.number(name, getattr(self, name), 0.0, _MAX_ECC_UM, unit="um"))
        for name in ("pinion_phase_deg", "gear_phase_deg"):
            object.__setattr__(self, name, _checks.number(name, getattr(self, name), -360.0, 360.0, unit="deg"))

    @classmethod
    def both(cls, eccentricity_um: float, phase_deg: float = 0.0) -> "Eccentricity":
        """The same eccentricity and phase on both wheels (the reference case's 20 um)."""
        return cls(eccentricity_um, eccentricity_um, phase_deg, phase_deg)

    @property
    def is_zero(self) -> bool:
        return self.pinion_eccentricity_um == 0.0 and self.gear_eccentricity_um == 0.0


@typing.final
class EccentricityForce(AbstractExcitation):
    """F(tau) = k_m(tau) delta_e(tau) [N] (module doc); a pytree, vmappable over draws.

    gms: (n_phase,) GMS over one mesh period [N/m]; e_m: (2,) eccentricities [m] of
    (pinion, gear); phase: (2,) [rad]; hx, hy: (2,) the mesh vector's x and y entries of
    each wheel; teeth: (z_p, z_g) (static); lookup: the phase the force is looked up by
    ("mesh" or "nominal", as `MeshExcitation.lookup`)."""

    gms: jax.Array
    e_m: jax.Array
    phase: jax.Array
    hx: jax.Array
    hy: jax.Array
    teeth: tuple = eqx.field(static=True)
    lookup: str = eqx.field(static=True, default="mesh")

    @property
    def hunting_period(self) -> int:
        return math.lcm(*self.teeth)

    @property
    def pair_curves(self) -> bool:
        return False

    def displacement(self, tau):
        """delta_e [m] at mesh phase(s) tau."""
        tau = jnp.asarray(tau, jnp.float64)
        z = jnp.asarray(self.teeth, jnp.float64)
        ang = 2.0 * jnp.pi * tau[..., None] / z + self.phase
        return jnp.sum(self.e_m * (self.hx * jnp.cos(ang) + self.hy * jnp.sin(ang)), -1)

    def force(self, tau):
        tau = jnp.asarray(tau, jnp.float64)
        k = periodic_interp(self.gms, jnp.mod(tau, 1.0) * self.gms.shape[-1])
        return k * self.displacement(tau)


def eccentricity_displacement(alpha_rad, theta_in, theta_out, e_in_m, e_out_m):
    """The group's spur model's term e_out sin(alpha + theta_out) - e_in sin(alpha + theta_in) [m]
    (for checks and plots)."""
    return e_out_m * jnp.sin(alpha_rad + theta_out) - e_in_m * jnp.sin(alpha_rad + theta_in)


def stage_lookup(st) -> str:
    """The phase a stage's profile excitation is looked up by: its deviation conventions'
    `excitation_phase` ("mesh", the default, or "nominal")."""
    conv = getattr(st, "deviations", None)
    return getattr(conv, "excitation_phase", "mesh") if conv is not None else "mesh"


# ---------------------------------------------------------------------- sums
def combine_excitations(*parts):
    """`combine(parts)`: one excitation from several of the same mesh (None entries
    dropped; None if all are None; a single one is returned as is). Their lookups must
    agree."""
    return combine(parts)


# ---------------------------------------------------------------------- pitch deviations
def pitch_tolerances(grade: int, module_mm: float, diameter_mm: float) -> tuple[float, float]:
    """(f_pT, F_pT) [um] of ISO 1328-1:2013 Eqs. (5), (6) for flank tolerance class
    `grade` (1..11) at normal module and reference diameter [mm], rounded as the standard."""
    from .tolerances import ISO2013_DIAMETER_MM, ISO2013_MODULE_MM, iso_round

    A = _checks.integer("pitch_grade", grade, 1, 11)
    m = _checks.number("module_mm", module_mm, *ISO2013_MODULE_MM, unit="mm", note="ISO 1328-1:2013 scope")
    d = _checks.number("diameter_mm", diameter_mm, *ISO2013_DIAMETER_MM, unit="mm", note="ISO 1328-1:2013 scope")
    s = math.sqrt(2.0) ** (A - 5)
    return iso_round((0.001 * d + 0.4 * m + 5.0) * s), iso_round((0.002 * d + 0.55 * math.sqrt(d) + 0.7 * m + 12.0) * s)


@dataclasses.dataclass(frozen=True)
class PitchErrorSpec:
    """Random pitch deviations of both wheels (module doc).

    grade: ISO 1328-1:2013 flank tolerance class 1..11 (tolerances at each wheel's
    module and reference diameter), or None with explicit tolerances; f_pt_um / F_p_um:
    single and total cumulative pitch tolerance [um] for both wheels (override the
    grade's; F_p_um default: 3 f_pt_um when no grade is given); wheels: "both", "pinion"
    or "gear" (the other keeps ideal pitch)."""

    grade: Optional[int] = None
    f_pt_um: Optional[float] = None
    F_p_um: Optional[float] = None
    wheels: str = "both"

    def __post_init__(self):
        if self.grade is not None:
            object.__setattr__(self, "grade", _checks.integer("pitch_grade", self.grade, 1, 11))
        for name in ("f_pt_um", "F_p_um"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _checks.number(name, v, 0.0, 1000.0, unit="um"))
        if self.grade is None and self.f_pt_um is None:
            raise ValueError("give pitch_grade (ISO 1328-1:2013 class 1..11) or f_pt_um")
        _checks.choice("wheels", self.wheels, ("both", "pinion", "gear"))

    def tolerances_um(self, geometry) -> dict:
        """{"pinion": (f_pT, F_pT), "gear": (...)} [um] for a `GearPairConfig`."""
        out = {}
        for w, z in (("pinion", geometry.teeth_pinion), ("gear", geometry.teeth_gear)):
            d = z * geometry.module_mm / math.cos(math.radians(geometry.helix_angle_deg))
            if self.grade is not None:
                f, F = pitch_tolerances(self.grade, geometry.module_mm, d)
            else:
                f, F = self.f_pt_um, 3.0 * self.f_pt_um
            f = self.f_pt_um if self.f_pt_um is not None else f
            F = self.F_p_um if self.F_p_um is not None else F
            if self.wheels not in ("both", w):
                f, F = 0.0, 0.0
            out[w] = (float(f), float(F))
        return out


def _draw_wheel(key, z: int, f_m, F_m):
    u = jax.random.uniform(key, (z,), jnp.float64, -1.0, 1.0)
    u = u - jnp.mean(u)                                   # the pitches close the circle
    s = u / jnp.maximum(1.0, jnp.max(jnp.abs(u))) * f_m   # |single pitch deviation| <= f_pt
    P = jnp.cumsum(s)
    P = P - jnp.mean(P)
    rng = jnp.max(P) - jnp.min(P)
    scale = jnp.where(rng > F_m, F_m / jnp.where(rng > 0, rng, 1.0), 1.0)
    return P * scale


def draw_pitch_deviations(key, geometry, spec: PitchErrorSpec):
    """(P_pinion (z_p,), P_gear (z_g,)) [m]: cumulative pitch deviation of every tooth
    (tooth i = column i of the excitation's tables) for one typed key (module doc);
    vmap over keys for a batch. Pinion uses fold_in(key, 0), the gear fold_in(key, 1)."""
    tol = spec.tolerances_um(geometry)
    P = _draw_wheel(jax.random.fold_in(key, 0), geometry.teeth_pinion, tol["pinion"][0] * 1e-6, tol["pinion"][1] * 1e-6)
    G = _draw_wheel(jax.random.fold_in(key, 1), geometry.teeth_gear, tol["gear"][0] * 1e-6, tol["gear"][1] * 1e-6)
    return P, G


def pitch_excitation(geometry, P_pinion, P_gear, options=None, conventions=None):
    """`MeshExcitation` of per-tooth pitch offsets [m] (arrays (z_p,), (z_g,), or batched
    (B, z)): a constant deviation over each tooth's profile through
    `excitation.deviation_excitation` (conventions: lookup and interpolation; constant
    rows make the row coordinate irrelevant)."""
    from .deviations import tooth_deviations
    from .excitation import deviation_excitation
    from .stiffness import GMSOptions

    P = np.asarray(P_pinion, np.float64)
    G = np.asarray(P_gear, np.float64)
    n = 2
    Dp = np.repeat(P[..., None, :], n, axis=-2)
    Dg = np.repeat(G[..., None, :], n, axis=-2)
    dev = tooth_deviations(Dp, Dg, coordinate="roll", unit="m", geometry=geometry)
    return deviation_excitation(geometry, dev, GMSOptions() if options is None else options, conventions)
