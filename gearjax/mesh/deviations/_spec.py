"""The configuration of the deviations: `DeviationConventions` (how deviations become a
force), `ProfileErrorSpec` (the random draws' distribution) and its tolerances, including
the ISO 1328-1 helix slope tolerance."""
from __future__ import annotations

import dataclasses
import math
from typing import Optional, Union

import jax

from ... import _checks
from ...conventions import Conventions
from ..geometry import GearPair, GearPairConfig
from ..tolerances import SOURCES, ProfileTolerances, iso_round, profile_tolerances


_GRADE_RANGE = {"bgu": (0, 12), "iso1328-2013": (1, 11), "iso1328-1995": (0, 12)}

#: profile coordinates of an explicit deviation matrix's rows (module docstring)
PROFILE_COORDINATES = ("roll", "radius", "reference")


def _is_traced_number(v) -> bool:
    return isinstance(v, jax.Array) and getattr(v, "shape", None) == ()


@dataclasses.dataclass(frozen=True)
class DeviationConventions:
    """How profile deviations become the mesh excitation force (docs/excitation.md).

    grid: the profile points of a random draw: "roll" (n_profile points uniform in the
        normalised roll distance ds; with linear interpolation the slope and sine terms of
        Eq. 14 are evaluated exactly at every contact point: the physical default) or
        "radius" (rows uniform in radius from the ICP to the tip, where the group's model
        samples Eq. 14, the random term one value per row).
    interpolation: between the profile points: "linear", or "spline" (the not-a-knot
        cubic spline of the group's model, MATLAB/Octave `spline`).
    excitation_phase: the mesh phase the error force is looked up by: "mesh" (the phase
        of the mesh stiffness, i.e. of the contact the deviation belongs to: physical) or
        "nominal" (the nominal input-shaft angle, speed x time, as the group's model,
        whose stiffness follows the pinion's state). With the simulator's phase
        "nominal" both are the same.

    `DeviationConventions()` is the physical default; `DeviationConventions.reference()`
    the group's model's (the `bgu_spur_17_38` preset's, `gearjax.presets.deviation_conventions_for`);
    both are the lowering of a `gearjax.conventions.Conventions` (`deviation_fields()`).
    """

    grid: str = "roll"
    interpolation: str = "linear"
    excitation_phase: str = "mesh"

    def __post_init__(self):
        _checks.choice("grid", self.grid, ("roll", "radius"))
        _checks.choice("interpolation", self.interpolation, ("linear", "spline"))
        _checks.choice("excitation_phase", self.excitation_phase, ("mesh", "nominal"))

    @classmethod
    def reference(cls) -> "DeviationConventions":
        """The group's spur model: rows uniform in radius, spline, nominal input angle
        (`gearjax.conventions.Conventions.reference().deviation_fields()`)."""
        return cls(**Conventions.reference().deviation_fields())

    @property
    def analytic(self) -> bool:
        """True when draws use the exact-evaluation quadrature (roll grid, linear)."""
        return self.grid == "roll" and self.interpolation == "linear"


def helix_slope_tolerance_um(grade: int, diameter_mm: float, face_width_mm: float) -> float:
    """Helix slope tolerance f_HbetaT [um] of ISO 1328-1:2013, Eq. (10):
    (0.05 sqrt(d) + 0.35 sqrt(b) + 4) sqrt(2)^(A - 5), d the reference diameter and b the
    face width [mm], class A = 1..11, rounded by the standard's rule (`iso_round`)."""
    a = _checks.integer("grade", grade, 1, 11, note="ISO 1328-1:2013 flank tolerance class of f_Hbeta")
    d = _checks.number("diameter_mm", diameter_mm, 0.0, None, lo_open=True, unit="mm")
    b = _checks.number("face_width_mm", face_width_mm, 0.0, None, lo_open=True, unit="mm")
    return iso_round((0.05 * math.sqrt(d) + 0.35 * math.sqrt(b) + 4.0) * math.sqrt(2.0) ** (a - 5))


@dataclasses.dataclass(frozen=True)
class ProfileErrorSpec:
    """Configuration of the random profile errors (validated at construction).

    grade, source: quality grade and tolerance source (see `gearjax.mesh.tolerances`).
        Ideal gears have ONE encoding: grade 0 of source "bgu" (the reference's
        convention: no errors), built by `ProfileErrorSpec.ideal()`; `is_ideal` tells.
    scatter: relative half-width of the uniform per-tooth scatter of f_Ha, f_f, n (0.1).
    n_cycles: sine cycles n of Eq. 14; None = 2.5 if z < 20 else 3.5 (per wheel); a
        number (both wheels) or a (pinion, gear) pair.
    n_profile: points of the random term along the profile (100).
    scale_f_Ha, scale_f_f, scale_random: factors (>= 0) on the three terms of Eq. 14, for
        calibration; stored in the runtime pytree `ProfileErrors` (traceable).
    f_Ha_um, f_f_um, random_amplitude_um: overrides of the tabulated tolerances [um, >= 0].
    helix_slope: add the per-tooth helix slope deviation f_Hbeta (ISO 1328-1): the slice at
        axial fraction zeta of the face (0 at the end that enters the mesh first, z = -W/2
        of `gearjax.dynamics.assembly`) gets the extra offset f_Hbeta (zeta - 1/2) (more
        material at the trailing end for f_Hbeta > 0; zero mean over the face). Nominal
        value: ISO 1328-1:2013 Eq. (10) at class A = grade, each wheel's reference
        diameter and the face width (`helix_slope_tolerance_um`; for the "bgu" source,
        whose grades follow DIN 3962, the ISO class of the same number: a documented
        choice); scattered per tooth like f_Ha. Off by default (the paper and the group's
        model have no helix deviation).
    f_Hbeta_um: override of that nominal [um, >= 0]; giving it switches the term on.
    conventions: `DeviationConventions` (physical default; a preset's from
        `gearjax.presets.profile_errors_for`).
    """

    grade: int = 7
    source: str = "bgu"
    scatter: float = 0.1
    n_cycles: Optional[Union[float, tuple]] = None
    n_profile: int = 100
    scale_f_Ha: float = 1.0
    scale_f_f: float = 1.0
    scale_random: float = 1.0
    f_Ha_um: Optional[float] = None
    f_f_um: Optional[float] = None
    random_amplitude_um: Optional[float] = None
    helix_slope: bool = False
    f_Hbeta_um: Optional[float] = None
    conventions: Optional[DeviationConventions] = None

    def __post_init__(self):
        if self.source not in SOURCES:
            raise ValueError(f"source = {self.source!r} is unknown; valid sources: {', '.join(SOURCES)}")
        g = self.grade
        if isinstance(g, bool) or not isinstance(g, (int, float)) or float(g) != int(g):
            raise ValueError(f"grade must be an integer, got {g!r}")
        lo, hi = _GRADE_RANGE[self.source]
        if not lo <= int(g) <= hi:
            raise ValueError(f"grade = {g} is outside its valid range [{lo}, {hi}] for source {self.source!r}")
        s = self.scatter
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not 0.0 <= s < 1.0:
            raise ValueError(f"scatter = {s!r} is outside its valid range [0, 1)")
        nc = self.n_cycles
        if nc is not None:
            vals = tuple(nc) if isinstance(nc, (tuple, list)) else (nc,)
            if len(vals) not in (1, 2) or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0
                    for v in vals):
                raise ValueError(f"n_cycles = {nc!r} must be None, a number > 0 or a (pinion, gear) pair")
            object.__setattr__(self, "n_cycles", tuple(float(v) for v in vals) if isinstance(nc, (tuple, list))
                               else float(nc))
        n = self.n_profile
        if isinstance(n, bool) or not isinstance(n, int) or not 2 <= n <= 100_000:
            raise ValueError(f"n_profile = {n!r} is outside its valid range [2, 100000]")
        for name in ("scale_f_Ha", "scale_f_f", "scale_random"):
            v = getattr(self, name)
            if _is_traced_number(v):
                continue                       # traced calibration value: checked by the caller
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} = {v!r} is outside its valid range [0, inf)")
        for name in ("f_Ha_um", "f_f_um", "random_amplitude_um"):
            v = getattr(self, name)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"{name} = {v!r} is outside its valid range [0, inf) um")
        _checks.flag("helix_slope", self.helix_slope)
        _checks.number("f_Hbeta_um", self.f_Hbeta_um, 0.0, None, unit="um", optional=True)
        if self.helix_slope and self.f_Hbeta_um is None and int(g) != 0 and not 1 <= int(g) <= 11:
            raise ValueError(f"grade = {g} is outside its valid range [1, 11] for helix_slope (ISO 1328-1:2013 "
                             f"classes); give f_Hbeta_um")
        if self.conventions is not None and not isinstance(self.conventions, DeviationConventions):
            raise ValueError(f"conventions must be a DeviationConventions or None (the train's), "
                             f"got {type(self.conventions).__name__}")

    @classmethod
    def ideal(cls) -> "ProfileErrorSpec":
        """Ideal gears: no profile errors (grade 0 of the reference's table)."""
        return cls(grade=0, source="bgu")

    @property
    def has_helix_slope(self) -> bool:
        """True when the f_Hbeta term is on and not zero."""
        if self.f_Hbeta_um is not None:
            return self.f_Hbeta_um > 0
        return bool(self.helix_slope) and self.grade != 0

    @property
    def is_ideal(self) -> bool:
        """True when every term of Eq. 14 (and f_Hbeta) is zero for any geometry."""
        if self.has_helix_slope:
            return False
        if self.grade == 0 and self.f_Ha_um is None and self.f_f_um is None and self.random_amplitude_um is None:
            return True
        return all(v == 0 for v in (self.f_Ha_um, self.f_f_um, self.random_amplitude_um))

    def helix_tolerances_um(self, geometry) -> tuple[float, float]:
        """(pinion, gear) nominal f_Hbeta [um] (0 when the term is off)."""
        if not self.has_helix_slope:
            return 0.0, 0.0
        if self.f_Hbeta_um is not None:
            return float(self.f_Hbeta_um), float(self.f_Hbeta_um)
        z_p, z_g, m_n, m_t, beta = _geometry_numbers(geometry)
        b = _face_width_mm(geometry)
        return tuple(helix_slope_tolerance_um(self.grade, m_t * z, b) for z in (z_p, z_g))

    def n_cycles_for(self, z: int, which: str) -> float:
        """Nominal sine cycles n of a wheel with z teeth."""
        nc = self.n_cycles
        if nc is None:
            return 2.5 if z < 20 else 3.5           # the group's spur model's rule of thumb (arXiv:2410.05073)
        if isinstance(nc, (tuple, list)):
            return float(nc[0] if which == "pinion" or len(nc) == 1 else nc[1])
        return float(nc)

    def tolerances(self, geometry) -> tuple[ProfileTolerances, ProfileTolerances]:
        """(pinion, gear) tolerances for this geometry (ISO sources use each wheel's
        reference diameter d = m_t z and the normal module)."""
        z_p, z_g, m_n, m_t, beta = _geometry_numbers(geometry)
        kw = dict(f_Ha_um=self.f_Ha_um, f_f_um=self.f_f_um, random_amplitude_um=self.random_amplitude_um)
        return tuple(profile_tolerances(self.grade, m_n, m_t * z, self.source, beta, **kw)
                     for z in (z_p, z_g))


def _geometry_numbers(geometry):
    """(z_p, z_g, m_n [mm], m_t [mm], beta [deg]) as Python numbers."""
    if isinstance(geometry, GearPairConfig):
        beta = geometry.helix_angle_deg
        m_n = geometry.module_mm
        return (int(geometry.teeth_pinion), int(geometry.teeth_gear), m_n,
                m_n / math.cos(math.radians(beta)), beta)
    if isinstance(geometry, GearPair):
        if isinstance(geometry.m_n, jax.core.Tracer) or isinstance(geometry.beta, jax.core.Tracer):
            raise ValueError("geometry: the tolerances need a concrete module and helix angle (pass the "
                             "GearPairConfig, or close over the GearPair instead of tracing it)")
        m_n, beta = float(geometry.m_n) * 1e3, math.degrees(float(geometry.beta))
        return geometry.z_p, geometry.z_g, m_n, m_n / math.cos(math.radians(beta)), beta
    raise ValueError(f"geometry must be a GearPairConfig or GearPair, got {type(geometry).__name__}")


def _face_width_mm(geometry) -> float:
    if isinstance(geometry, GearPairConfig):
        return float(geometry.face_width_mm)
    return float(geometry.width) * 1e3
