"""Gear-pair geometry: a plain validated config lowered to a runtime pytree.

`GearPairConfig` holds user-facing parameters in customary units (mm, um, deg, GPa)
and is validated once, at construction, with errors naming the field and its valid
range. `GearPairConfig.to_runtime()` lowers it to `GearPair`, an `equinox.Module`
holding float64 scalars in SI units, so geometry parameters can be traced, vmapped
and differentiated without recompiling.

Involute geometry: ISO 21771 / standard textbook relations (transverse module
`m_t = m_n / cos(beta)`, `tan(alpha_t) = tan(alpha_n) / cos(beta)`,
`tan(beta_b) = tan(beta) cos(alpha_t)`); contact ratios per ISO 6336-1.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import equinox as eqx
import jax.numpy as jnp

from .. import _checks

__all__ = ["GearPairConfig", "GearPair", "WheelProps"]


@dataclasses.dataclass(frozen=True)
class GearPairConfig:
    """A single external involute gear pair (pinion drives gear), customary units.

    Parameters
    ----------
    module_mm : normal module m_n [mm].
    teeth_pinion, teeth_gear : tooth counts z_p (driving), z_g (driven).
    face_width_mm : face width W [mm], common to both wheels.
    pressure_angle_deg : normal pressure angle alpha_n [deg].
    helix_angle_deg : helix angle beta at the pitch circle [deg], 0 for spur.
    addendum_coef, dedendum_coef : addendum / dedendum in units of m_n.
    bore_radius_mm : bore ("hole") radius of both wheels [mm]; the inner radius
        of Sainsot's fillet-foundation formula.
    tip_relief : parabolic tip relief on both wheels, on/off.
    tip_relief_length_mm : radial extent of the relief, measured down from the tip [mm].
    tip_relief_depth_um : half-thickness removed at the tip [um] ("removal"), or, with
        tip_relief_convention "bgu", the drop from the relief edge to the tip (the group's
        public model, where 1 mm x 1 mm removes about 0.45 mm at a module-3 tip).
    crowning_um : parabolic lead crowning height C_b at each face end, both wheels [um]
        (0 = none); makes the GMS load-dependent (`gearjax.mesh.crowning`).
    youngs_modulus_gpa, poisson_ratio, density_kg_m3 : material (both wheels).
    mass_*_kg, polar_inertia_*_kgm2, tilt_inertia_*_kgm2 : overrides of the
        disc formulas (None = computed).
    inertia_formula : "disc" (polar m R^2/2, diametral m (3R^2 + W^2)/12) or "bgu"
        (the group's public model: diametral m (3R^2 + W^2), no division by 12).
    """

    module_mm: float = 2.0
    teeth_pinion: int = 20
    teeth_gear: int = 40
    face_width_mm: float = 20.0
    pressure_angle_deg: float = 20.0
    helix_angle_deg: float = 0.0
    addendum_coef: float = 1.0
    dedendum_coef: float = 1.25
    bore_radius_mm: float = 10.0
    tip_relief: bool = False
    tip_relief_length_mm: float = 1.0
    tip_relief_depth_um: float = 10.0
    crowning_um: float = 0.0
    youngs_modulus_gpa: float = 210.0
    poisson_ratio: float = 0.3
    density_kg_m3: float = 7840.0
    mass_pinion_kg: Optional[float] = None
    mass_gear_kg: Optional[float] = None
    polar_inertia_pinion_kgm2: Optional[float] = None
    polar_inertia_gear_kgm2: Optional[float] = None
    tilt_inertia_pinion_kgm2: Optional[float] = None
    tilt_inertia_gear_kgm2: Optional[float] = None
    inertia_formula: str = "disc"
    tip_relief_convention: str = "removal"

    def __post_init__(self):
        self.validate()

    def replace(self, **kw) -> "GearPairConfig":
        """A copy with some fields changed (validated again)."""
        unknown = set(kw) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"unknown geometry field(s): {', '.join(sorted(unknown))}")
        return dataclasses.replace(self, **kw)

    # ------------------------------------------------------------------ checks
    def validate(self) -> None:
        """Check every field (ValueError naming it and its valid range)."""
        c = _checks
        set_ = lambda name, v: object.__setattr__(self, name, v)
        for name in ("teeth_pinion", "teeth_gear"):
            set_(name, c.integer(name, getattr(self, name), 6, 10_000, unit="teeth"))
        for f in dataclasses.fields(self):        # NumPy / JAX scalars -> Python floats (float64 math)
            v = getattr(self, f.name)
            if f.name not in ("teeth_pinion", "teeth_gear") and not isinstance(v, (str, bool, type(None))):
                set_(f.name, c.number(f.name, v))
        c.number("module_mm", self.module_mm, 0.0, 100.0, lo_open=True, hi_open=True, unit="mm")
        c.number("face_width_mm", self.face_width_mm, 0.0, 2000.0, lo_open=True, hi_open=True, unit="mm")
        c.number("pressure_angle_deg", self.pressure_angle_deg, 10.0, 35.0, unit="deg")
        c.number("helix_angle_deg", self.helix_angle_deg, 0.0, 45.0, hi_open=True, unit="deg")
        c.number("addendum_coef", self.addendum_coef, 0.0, 2.0, lo_open=True)
        c.number("dedendum_coef", self.dedendum_coef, self.addendum_coef, 2.5, lo_open=True)
        c.number("poisson_ratio", self.poisson_ratio, 0.0, 0.5, lo_open=True, hi_open=True)
        c.number("youngs_modulus_gpa", self.youngs_modulus_gpa, 0.0, 2000.0, lo_open=True, hi_open=True, unit="GPa")
        c.number("density_kg_m3", self.density_kg_m3, 0.0, 50000.0, lo_open=True, hi_open=True, unit="kg/m^3")
        c.number("crowning_um", self.crowning_um, 0.0, 1000.0, unit="um")
        c.number("bore_radius_mm", self.bore_radius_mm, 0.0, None, lo_open=True, unit="mm")
        c.flag("tip_relief", self.tip_relief)
        c.choice("tip_relief_convention", self.tip_relief_convention, ("removal", "bgu"))
        c.choice("inertia_formula", self.inertia_formula, ("disc", "bgu"))
        c.number("tip_relief_length_mm", self.tip_relief_length_mm, 0.0, None, lo_open=True, unit="mm")
        c.number("tip_relief_depth_um", self.tip_relief_depth_um, 0.0, None, lo_open=True, unit="um")
        for name in ("mass_pinion_kg", "mass_gear_kg", "polar_inertia_pinion_kgm2",
                     "polar_inertia_gear_kgm2", "tilt_inertia_pinion_kgm2", "tilt_inertia_gear_kgm2"):
            c.number(name, getattr(self, name), 0.0, None, lo_open=True, optional=True)
        # Face width against the slice width is checked by GMSOptions.check_against.
        m = self.module_mm
        ha, hf = self.addendum_coef * m, self.dedendum_coef * m
        if self.tip_relief:
            c.number("tip_relief_length_mm", self.tip_relief_length_mm, 0.0, ha, lo_open=True, unit="mm",
                     note="within the addendum")
            c.number("tip_relief_depth_um", self.tip_relief_depth_um, 0.0, ha * 1e3, lo_open=True, unit="um",
                     note="no deeper than the addendum")
        g = self._derived_float()
        for w, rf in (("pinion", g["rf_p"]), ("gear", g["rf_g"])):
            if rf <= 0:
                raise ValueError(f"teeth_{w} = {getattr(self, 'teeth_' + w)} with module_mm = {self.module_mm:g}: "
                                 f"the {w} root circle has no positive radius (more teeth or a smaller dedendum_coef)")
            c.number("bore_radius_mm", self.bore_radius_mm, 0.0, round(0.95 * rf, 4), lo_open=True, hi_open=True,
                     unit="mm", note=f"below 95 % of the {w} root radius {rf:.4g} mm of teeth_{w} = "
                     f"{getattr(self, 'teeth_' + w)}, module_mm = {self.module_mm:g}")
        # Involute interference: contact must start above each wheel's base-circle
        # tangency point on the line of action (ISO 21771 path of contact).
        for w, s0 in (("pinion", g["s_icp_p"]), ("gear", g["s_icp_g"])):
            if not s0 > 0:
                raise ValueError(
                    f"teeth_{w} = {getattr(self, 'teeth_' + w)}: involute interference, contact "
                    f"would start below the {w} base-circle tangency point (undercut); use more "
                    f"teeth or a smaller addendum_coef")
        if not g["eps_alpha"] >= 1.0:
            raise ValueError(
                f"transverse contact ratio {g['eps_alpha']:.4f} is outside its valid range [1, inf): "
                f"check addendum_coef, teeth_pinion, teeth_gear, pressure_angle_deg")

    def _derived_float(self) -> dict:
        """Derived geometry with Python floats (for validation and reports), SI units."""
        mn = self.module_mm * 1e-3
        beta = math.radians(self.helix_angle_deg)
        an = math.radians(self.pressure_angle_deg)
        mt = mn / math.cos(beta)
        at = math.atan(math.tan(an) / math.cos(beta))
        zp, zg = float(self.teeth_pinion), float(self.teeth_gear)
        r_p, r_g = mt * zp / 2, mt * zg / 2
        rb_p, rb_g = r_p * math.cos(at), r_g * math.cos(at)
        ra_p, ra_g = r_p + self.addendum_coef * mn, r_g + self.addendum_coef * mn
        rf_p, rf_g = r_p - self.dedendum_coef * mn, r_g - self.dedendum_coef * mn
        L = (r_p + r_g) * math.sin(at)
        sa_p = math.sqrt(ra_p**2 - rb_p**2)
        sa_g = math.sqrt(ra_g**2 - rb_g**2)
        pbt = math.pi * mt * math.cos(at)
        eps_a = (sa_p + sa_g - L) / pbt
        eps_b = self.face_width_mm * 1e-3 * math.sin(beta) / (math.pi * mn)
        return dict(rf_p=rf_p * 1e3, rf_g=rf_g * 1e3, s_icp_p=L - sa_g, s_icp_g=L - sa_p,
                    eps_alpha=eps_a, eps_beta=eps_b)

    # ------------------------------------------------------------------ lowering
    def to_runtime(self) -> "GearPair":
        """Lower to the runtime pytree (SI units, float64 scalars)."""
        f = lambda v: jnp.asarray(float(v), dtype=jnp.float64)
        relief = 1.0 if self.tip_relief else 0.0
        ov = lambda v: None if v is None else f(v)
        return GearPair(
            m_n=f(self.module_mm * 1e-3), z_p=int(self.teeth_pinion), z_g=int(self.teeth_gear),
            width=f(self.face_width_mm * 1e-3), alpha_n=f(math.radians(self.pressure_angle_deg)),
            beta=f(math.radians(self.helix_angle_deg)), ha=f(self.addendum_coef),
            hf=f(self.dedendum_coef), r_bore=f(self.bore_radius_mm * 1e-3),
            relief_on=f(relief), relief_length=f(self.tip_relief_length_mm * 1e-3),
            relief_depth=f(self.tip_relief_depth_um * 1e-6),
            relief_bgu=f(1.0 if self.tip_relief_convention == "bgu" else 0.0), crowning=f(self.crowning_um * 1e-6),
            E=f(self.youngs_modulus_gpa * 1e9), nu=f(self.poisson_ratio), rho=f(self.density_kg_m3),
            mass_pinion=ov(self.mass_pinion_kg), mass_gear=ov(self.mass_gear_kg),
            polar_inertia_pinion=ov(self.polar_inertia_pinion_kgm2),
            polar_inertia_gear=ov(self.polar_inertia_gear_kgm2),
            tilt_inertia_pinion=ov(self.tilt_inertia_pinion_kgm2), tilt_inertia_gear=ov(self.tilt_inertia_gear_kgm2),
            tilt_div=f(12.0 if self.inertia_formula == "disc" else 1.0),
        )

    def summary(self) -> dict:
        """Geometry summary (radii in mm, ratios, masses, inertias) as plain floats."""
        return self.to_runtime().summary()


class WheelProps(eqx.Module):
    """Radii [m] and the mass properties of one wheel (z: tooth count, static)."""

    z: int = eqx.field(static=True)
    r_pitch: jnp.ndarray
    r_base: jnp.ndarray
    r_tip: jnp.ndarray
    r_root: jnp.ndarray
    mass: jnp.ndarray
    polar_inertia: jnp.ndarray
    tilt_inertia: jnp.ndarray


class GearPair(eqx.Module):
    """Runtime gear-pair geometry, SI units (lowered from `GearPairConfig`).

    Tooth counts are static Python ints (they set array shapes); every other field is a
    float64 leaf (traceable, differentiable). The mass/inertia overrides are None when
    the disc formulas apply."""

    z_p: int = eqx.field(static=True)
    z_g: int = eqx.field(static=True)
    m_n: jnp.ndarray
    width: jnp.ndarray
    alpha_n: jnp.ndarray
    beta: jnp.ndarray
    ha: jnp.ndarray
    hf: jnp.ndarray
    r_bore: jnp.ndarray
    relief_on: jnp.ndarray
    relief_length: jnp.ndarray
    relief_depth: jnp.ndarray
    relief_bgu: jnp.ndarray
    crowning: jnp.ndarray
    E: jnp.ndarray
    nu: jnp.ndarray
    rho: jnp.ndarray
    tilt_div: jnp.ndarray
    mass_pinion: Optional[jnp.ndarray] = None
    mass_gear: Optional[jnp.ndarray] = None
    polar_inertia_pinion: Optional[jnp.ndarray] = None
    polar_inertia_gear: Optional[jnp.ndarray] = None
    tilt_inertia_pinion: Optional[jnp.ndarray] = None
    tilt_inertia_gear: Optional[jnp.ndarray] = None

    # -------------------------------------------------------------- transverse
    @property
    def m_t(self):
        """Transverse module [m]."""
        return self.m_n / jnp.cos(self.beta)

    @property
    def alpha_t(self):
        """Transverse pressure angle [rad]."""
        return jnp.arctan(jnp.tan(self.alpha_n) / jnp.cos(self.beta))

    @property
    def beta_b(self):
        """Base helix angle [rad]: tan(beta_b) = tan(beta) cos(alpha_t)."""
        return jnp.arctan(jnp.tan(self.beta) * jnp.cos(self.alpha_t))

    @property
    def G(self):
        """Shear modulus [Pa], E / (2 (1 + nu))."""
        return self.E / (2.0 * (1.0 + self.nu))

    def wheel(self, which: str) -> WheelProps:
        """Radii and mass properties of "pinion" or "gear" (disc at the pitch radius)."""
        if which not in ("pinion", "gear"):
            raise ValueError(f"which = {which!r} is not one of: pinion, gear")
        z = self.z_p if which == "pinion" else self.z_g
        r = self.m_t * z / 2.0
        mass = self.rho * jnp.pi * r**2 * self.width
        polar = mass * r**2 / 2.0
        tilt = mass * (3.0 * r**2 + self.width**2) / self.tilt_div
        m_o = getattr(self, f"mass_{which}")
        j_o = getattr(self, f"polar_inertia_{which}")
        i_o = getattr(self, f"tilt_inertia_{which}")
        mass_o = mass if m_o is None else m_o
        scale = mass_o / mass             # inertias scale with an overridden mass unless overridden
        return WheelProps(
            z=z, r_pitch=r, r_base=r * jnp.cos(self.alpha_t), r_tip=r + self.ha * self.m_n,
            r_root=r - self.hf * self.m_n, mass=mass_o,
            polar_inertia=polar * scale if j_o is None else j_o,
            tilt_inertia=tilt * scale if i_o is None else i_o)

    @property
    def center_distance(self):
        """Working centre distance [m] (standard, no profile shift)."""
        return self.m_t * (self.z_p + self.z_g) / 2.0

    @property
    def line_of_action_length(self):
        """Distance between the base-circle tangency points T1 T2 [m]."""
        return self.center_distance * jnp.sin(self.alpha_t)

    @property
    def base_pitch(self):
        """Transverse base pitch p_bt [m]."""
        return jnp.pi * self.m_t * jnp.cos(self.alpha_t)

    def roll_limits(self):
        """Pinion roll distances (from its tangency point T1) at the initial contact
        point and at the pinion tip [m]; their difference is the path of contact."""
        p, g = self.wheel("pinion"), self.wheel("gear")
        s_tip = jnp.sqrt(p.r_tip**2 - p.r_base**2)
        s_icp = self.line_of_action_length - jnp.sqrt(g.r_tip**2 - g.r_base**2)
        return s_icp, s_tip

    @property
    def eps_alpha(self):
        """Transverse contact ratio (ISO 6336-1)."""
        s0, s1 = self.roll_limits()
        return (s1 - s0) / self.base_pitch

    @property
    def eps_beta(self):
        """Overlap ratio W sin(beta) / (pi m_n)."""
        return self.width * jnp.sin(self.beta) / (jnp.pi * self.m_n)

    @property
    def eps_gamma(self):
        """Total contact ratio eps_alpha + eps_beta."""
        return self.eps_alpha + self.eps_beta

    def summary(self) -> dict:
        """Plain-float summary: radii in mm, contact ratios, masses, inertias."""
        out = {}
        for w in ("pinion", "gear"):
            p = self.wheel(w)
            out[w] = {
                "teeth": p.z,
                "pitch_radius_mm": float(p.r_pitch) * 1e3, "base_radius_mm": float(p.r_base) * 1e3,
                "tip_radius_mm": float(p.r_tip) * 1e3, "root_radius_mm": float(p.r_root) * 1e3,
                "mass_kg": float(p.mass), "polar_inertia_kgm2": float(p.polar_inertia),
                "tilt_inertia_kgm2": float(p.tilt_inertia)}
        out.update(
            transverse_module_mm=float(self.m_t) * 1e3,
            transverse_pressure_angle_deg=math.degrees(float(self.alpha_t)),
            base_helix_angle_deg=math.degrees(float(self.beta_b)),
            center_distance_mm=float(self.center_distance) * 1e3,
            transverse_contact_ratio=float(self.eps_alpha), overlap_ratio=float(self.eps_beta),
            total_contact_ratio=float(self.eps_gamma))
        return out
