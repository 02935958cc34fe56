"""Per-tooth profile deviations of both wheels: random draws (paper Sec. 2.6, Eqs. 14-17)
and explicit (measured or replayed) deviation matrices.

Random draws. For each tooth of each wheel (paper Sec. 2.6; the per-tooth scatter as the group's public spur model, arXiv:2410.05073):

    e(ds) = f_Ha ds + (f_f / 2) sin(2 pi n ds + phi) + Err rand(ds)        (Eq. 14)

with ds in [0, 1] the normalised roll coordinate of the contact point on that wheel,
0 at its initial contact point (ICP) and 1 at its tip:

    s = sqrt(r^2 - r_b^2),  ds = (s - s_ICP) / (s_tip - s_ICP)              (Eqs. 15, 16)

and the mesh error e = e_pinion + e_gear (Eq. 17). Per tooth, f_Ha, f_f and n are drawn
uniform on nominal * [1 - scatter, 1 + scatter] (scatter 0.1), phi uniform on [-pi, pi],
and rand iid uniform on [-1, 1] at n_profile points of the profile grid. The nominal n is
2.5 for fewer than 20 teeth, else 3.5 (the reference's rule of thumb). Errors are constant
along the face width; an optional per-tooth helix slope deviation f_Hbeta (ISO 1328-1)
adds f_Hbeta (zeta - 1/2) at the axial fraction zeta of the face. All stored values are in
metres. The group's model draws the same distribution: fitting Eq. 14 to each column of
its DIN7 draw (tests/data/bgu-spur/s17_38_din7_seed11_errs_*_um.csv, rows uniform in
radius, s = roll fraction) leaves residuals <= 0.37 um (its Err is 0.3 um) with f_Ha in
8.2-9.9 um, f_f in 9.9-12.1 um and n in 2.28-2.72 / 3.15-3.83 (pinion / gear): nominal
9 / 11 um, 2.5 / 3.5, +-10 %.

How deviations become a force is set by `DeviationConventions` (docs/excitation.md):
the profile grid of a draw ("roll": n_profile points uniform in ds, the deterministic
terms evaluated exactly at each contact point — the physical default; "radius": rows
uniform in radius, as the group's model samples its matrices), the interpolation between
points ("linear"; "spline": not-a-knot cubic, as the group's model) and the phase that
the error force follows ("mesh": the same contact phase as the mesh stiffness, physical;
"nominal": the nominal input-shaft angle, as the group's model).

Explicit deviations (`ToothDeviations`, `tooth_deviations`, `load_deviations`): per-tooth
matrices (points along the profile x teeth) with their profile coordinate stated:
"roll" (rows uniform in ds from the ICP to the tip), "radius" (rows uniform in radius
from the ICP to the tip) or "reference" (the group's model's matrices as it applies
them: rows uniform in radius, the gear's stored flipped — row 0 at its tip, because a
new contact starts at the pinion's root and the gear's tip — and row i meeting at the
time fraction i / (n - 1) of the pair's contact, whatever the GMS path).
"""
from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path
from typing import Optional, Union

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ... import _checks
from ..geometry import GearPair, GearPairConfig
from ..tolerances import SOURCES, ProfileTolerances, iso_round, profile_tolerances

__all__ = ["ProfileErrorSpec", "WheelErrors", "ProfileErrors", "draw_profile_errors", "e_wheel",
           "wheel_profiles", "profile_coordinates", "check_key", "ideal_profile_errors",
           "DeviationConventions", "ToothDeviations", "tooth_deviations",
           "deviations_from_errors", "load_deviations", "save_deviations", "row_coordinates",
           "helix_slope_tolerance_um", "PROFILE_COORDINATES"]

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
    the group's model's (the `bgu_spur_17_38` preset's, `gearjax.presets.deviation_conventions_for`).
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
        """The group's spur model: rows uniform in radius, spline, nominal input angle."""
        return cls(grid="radius", interpolation="spline", excitation_phase="nominal")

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


def check_key(key):
    """Validate a jax PRNG key (typed key of shape () or raw uint32 key of shape (2,))."""
    dt = getattr(key, "dtype", None)
    shape = getattr(key, "shape", None)
    if dt is not None and isinstance(key, (jax.Array, np.ndarray)):
        if jax.dtypes.issubdtype(dt, jax.dtypes.prng_key):
            if shape != ():
                raise ValueError(f"key must be a single PRNG key (shape ()), got shape {shape}; "
                                 f"use jax.vmap over a batch of keys")
            return key
        if dt == jnp.uint32 and shape == (2,):
            return key
    desc = f"{type(key).__name__}" + (f" dtype {dt} shape {shape}" if dt is not None else "")
    raise ValueError(f"key must be a jax PRNG key (jax.random.key(seed), or a uint32 array of "
                     f"shape (2,)), got {desc}")


@typing.final
class WheelErrors(eqx.Module):
    """Per-tooth error parameters of one wheel, SI units.

    f_Ha, f_f: (z,) [m]; n: (z,) sine cycles; phase: (z,) [rad];
    random: (z, n_profile) [m], the random term at the n_profile points of the profile grid
    (`DeviationConventions.grid`: ds = linspace(0, 1, n_profile) for "roll", rows uniform
    in radius for "radius"); f_Hbeta: (z,) [m] helix slope deviation (0 when off).
    """

    f_Ha: jax.Array
    f_f: jax.Array
    n: jax.Array
    phase: jax.Array
    random: jax.Array
    f_Hbeta: jax.Array

    @property
    def z(self) -> int:
        return self.f_Ha.shape[-1]


@typing.final
class ProfileErrors(eqx.Module):
    """Profile errors of both wheels of a pair (a pytree; vmappable over draws).

    scale_f_Ha, scale_f_f, scale_random: float64 scalars multiplying the three terms of
    Eq. 14 (traceable, for calibration).
    """

    pinion: WheelErrors
    gear: WheelErrors
    scale_f_Ha: jax.Array
    scale_f_f: jax.Array
    scale_random: jax.Array

    def with_scales(self, f_Ha=None, f_f=None, random=None) -> "ProfileErrors":
        """A copy with some scale factors replaced (values may be traced)."""
        new = self
        for name, v in (("scale_f_Ha", f_Ha), ("scale_f_f", f_f), ("scale_random", random)):
            if v is not None:
                new = eqx.tree_at(lambda e, n=name: getattr(e, n), new, jnp.asarray(v, jnp.float64))
        return new

    def wheel(self, which: str) -> WheelErrors:
        if which not in ("pinion", "gear"):
            raise ValueError(f"wheel = {which!r} must be 'pinion' or 'gear'")
        return self.pinion if which == "pinion" else self.gear


def _zeros_wheel(z: int, n_profile: int, n_nom: float) -> WheelErrors:
    zf = jnp.zeros(z, jnp.float64)
    return WheelErrors(f_Ha=zf, f_f=zf, n=jnp.full(z, n_nom, jnp.float64), phase=zf,
                       random=jnp.zeros((z, n_profile), jnp.float64), f_Hbeta=zf)


def _wheel_from_uniform(u, tol: ProfileTolerances, n_nom: float, scatter: float, f_Hb) -> WheelErrors:
    """Per-tooth parameters from u, shape (4 + n_profile, z), uniform on [-1, 1); f_Hb: (z,) [m]."""
    s = scatter
    return WheelErrors(
        f_Ha=tol.f_Ha_um * 1e-6 * (1.0 + s * u[0]),      # uniform on nominal * [1 - s, 1 + s]
        f_f=tol.f_f_um * 1e-6 * (1.0 + s * u[1]),
        n=n_nom * (1.0 + s * u[2]),
        phase=jnp.pi * u[3],                             # uniform on [-pi, pi)
        random=tol.random_amplitude_um * 1e-6 * u[4:].T,  # iid uniform on [-Err, Err)
        f_Hbeta=f_Hb)


def _scales(spec, scales):
    if scales is None:
        scales = (spec.scale_f_Ha, spec.scale_f_f, spec.scale_random)
    return tuple(jnp.asarray(v, jnp.float64) for v in scales)


def ideal_profile_errors(geometry, spec: ProfileErrorSpec = ProfileErrorSpec.ideal()) -> ProfileErrors:
    """Exactly zero errors with the shapes of `draw_profile_errors`."""
    z_p, z_g, *_ = _geometry_numbers(geometry)
    sa, sb, sc = _scales(spec, None)
    return ProfileErrors(pinion=_zeros_wheel(z_p, spec.n_profile, spec.n_cycles_for(z_p, "pinion")),
                         gear=_zeros_wheel(z_g, spec.n_profile, spec.n_cycles_for(z_g, "gear")),
                         scale_f_Ha=sa, scale_f_f=sb, scale_random=sc)


def draw_profile_errors(key, geometry, spec: ProfileErrorSpec = ProfileErrorSpec(),
                        scales=None) -> ProfileErrors:
    """Draw random per-tooth profile errors of both wheels.

    key: jax PRNG key (same key -> bit-identical draw; vmappable over keys).
    geometry: `GearPairConfig` or a concrete `GearPair` (tooth counts are static).
    spec: `ProfileErrorSpec`. scales: optional (f_Ha, f_f, random) factors overriding
    the spec's (may be traced).
    """
    if not isinstance(spec, ProfileErrorSpec):
        raise ValueError(f"spec must be a ProfileErrorSpec, got {type(spec).__name__}")
    return draw_with_args(key, profile_draw_args(geometry, spec), spec, scales)


def profile_draw_args(geometry, spec: ProfileErrorSpec) -> tuple:
    """What a draw takes from the geometry, as hashable numbers: (z_p, z_g, tolerances of
    both wheels, helix-slope tolerances, cycles per wheel, the spec without its scales).
    Geometries with the same tolerance classes share them (and one compiled draw)."""
    z_p, z_g, *_ = _geometry_numbers(geometry)
    tol_p, tol_g = spec.tolerances(geometry)
    hb = spec.helix_tolerances_um(geometry)
    n_p, n_g = spec.n_cycles_for(z_p, "pinion"), spec.n_cycles_for(z_g, "gear")
    static = dataclasses.replace(spec, scale_f_Ha=1.0, scale_f_f=1.0, scale_random=1.0)
    return (z_p, z_g, tol_p, tol_g, hb, n_p, n_g, static)


def draw_with_args(key, args: tuple, spec: ProfileErrorSpec, scales=None) -> ProfileErrors:
    """`draw_profile_errors` from `profile_draw_args` (traceable in the key)."""
    return _draw_jit(check_key(key), _scales(spec, scales), *args)


@eqx.filter_jit
def _draw_jit(key, scales, z_p, z_g, tol_p, tol_g, hb, n_p, n_g, spec):
    sa, sb, sc = scales
    profile_zero = spec.is_ideal or (tol_p.is_zero and tol_g.is_zero)
    if profile_zero and not spec.has_helix_slope:
        return ProfileErrors(pinion=_zeros_wheel(z_p, spec.n_profile, n_p),
                             gear=_zeros_wheel(z_g, spec.n_profile, n_g),
                             scale_f_Ha=sa, scale_f_f=sb, scale_random=sc)
    # one uniform draw for both wheels (columns: pinion teeth, then gear teeth); a single
    # 1-D threefry call keeps the XLA compile short. Deterministic in the key.
    n_u = (4 + spec.n_profile) * (z_p + z_g)
    u = jax.random.uniform(key, (n_u,), jnp.float64, -1.0, 1.0).reshape(4 + spec.n_profile, z_p + z_g)
    if spec.has_helix_slope:
        # its own stream (fold_in), so switching the term on leaves the profile draw unchanged
        uh = jax.random.uniform(jax.random.fold_in(key, 1), (z_p + z_g,), jnp.float64, -1.0, 1.0)
        hb_p = hb[0] * 1e-6 * (1.0 + spec.scatter * uh[:z_p])
        hb_g = hb[1] * 1e-6 * (1.0 + spec.scatter * uh[z_p:])
    else:
        hb_p, hb_g = jnp.zeros(z_p, jnp.float64), jnp.zeros(z_g, jnp.float64)
    return ProfileErrors(pinion=_wheel_from_uniform(u[:, :z_p], tol_p, n_p, spec.scatter, hb_p),
                         gear=_wheel_from_uniform(u[:, z_p:], tol_g, n_g, spec.scatter, hb_g),
                         scale_f_Ha=sa, scale_f_f=sb, scale_random=sc)


def e_wheel(errors: ProfileErrors, wheel: str, tooth, ds):
    """Eq. 14: profile error [m] of `tooth` of `wheel` ("pinion"/"gear") at normalised
    roll coordinate ds (clipped to [0, 1]); tooth (int array) and ds broadcast. The random
    term is interpolated linearly on its roll grid (`DeviationConventions.grid` "roll");
    for a draw on the "radius" grid, `deviations_from_errors` gives its rows exactly."""
    errors.wheel(wheel)                               # validates the name
    return _e_wheel_jit(errors, wheel, jnp.asarray(tooth), jnp.asarray(ds, jnp.float64))


@eqx.filter_jit
def _e_wheel_jit(errors, wheel, tooth, ds):
    w = errors.wheel(wheel)
    ds = jnp.clip(ds, 0.0, 1.0)
    tooth, ds = jnp.broadcast_arrays(tooth, ds)
    npf = w.random.shape[-1]
    u = ds * (npf - 1)
    i0 = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, npf - 2)
    t = u - i0
    rnd = w.random[tooth, i0] * (1.0 - t) + w.random[tooth, i0 + 1] * t
    return (errors.scale_f_Ha * w.f_Ha[tooth] * ds
            + errors.scale_f_f * 0.5 * w.f_f[tooth] * jnp.sin(2.0 * jnp.pi * w.n[tooth] * ds + w.phase[tooth])
            + errors.scale_random * rnd)


def wheel_profiles(errors: ProfileErrors, wheel: str, ds):
    """Errors [m] of every tooth of `wheel` at ds: shape (z,) + ds.shape."""
    ds = jnp.asarray(ds, jnp.float64)
    z = errors.wheel(wheel).z
    teeth = jnp.arange(z).reshape((z,) + (1,) * ds.ndim)
    return e_wheel(errors, wheel, teeth, ds[None])


def profile_coordinates(pair: GearPair, lam, path: str = "line_of_action"):
    """Eqs. 15-16 on both wheels: (ds_pinion, ds_gear) at path positions lam in [0, 1].

    lam = 0 is the pinion ICP (gear tip), lam = 1 the pinion tip (gear ICP), so ds_gear
    runs the opposite way (Fig. 10). With path "line_of_action" ds_pinion = lam and
    ds_gear = 1 - lam (to rounding); with "reference" the radii run linearly in lam.
    """
    if path not in ("line_of_action", "reference"):
        raise ValueError(f"path = {path!r} must be 'line_of_action' or 'reference'")
    return _profile_coordinates_jit(pair, jnp.asarray(lam, jnp.float64), path)


@eqx.filter_jit
def _profile_coordinates_jit(pair, lam, path):
    from ..stiffness import contact_radii

    r_p, r_g = contact_radii(pair, lam, path)
    p, g = pair.wheel("pinion"), pair.wheel("gear")
    s0, s1 = pair.roll_limits()                       # pinion roll at its ICP and at its tip
    L = pair.line_of_action_length
    s_p = jnp.sqrt(jnp.maximum(r_p**2 - p.r_base**2, 0.0))
    s_g = jnp.sqrt(jnp.maximum(r_g**2 - g.r_base**2, 0.0))
    sg_icp = L - s1                                   # gear ICP: where the pinion tip meets it
    sg_tip = jnp.sqrt(g.r_tip**2 - g.r_base**2)
    ds_p = (s_p - s0) / (s1 - s0)
    ds_g = (s_g - sg_icp) / (sg_tip - sg_icp)
    return jnp.clip(ds_p, 0.0, 1.0), jnp.clip(ds_g, 0.0, 1.0)


# ============================================================== explicit deviations
def _wheel_radii(pair: GearPair):
    """((r_icp, r_tip) pinion, (r_icp, r_tip) gear, (s_icp, s_tip) pinion, (s_icp, s_tip) gear) [m]."""
    p, g = pair.wheel("pinion"), pair.wheel("gear")
    s0, s1 = pair.roll_limits()
    L = pair.line_of_action_length
    sg0 = L - s1                                     # gear ICP: where the pinion tip meets it
    sg1 = jnp.sqrt(g.r_tip**2 - g.r_base**2)
    rp0 = jnp.sqrt(p.r_base**2 + s0**2)
    rg0 = jnp.sqrt(g.r_base**2 + sg0**2)
    return (rp0, p.r_tip), (rg0, g.r_tip), (s0, s1), (sg0, sg1)


def row_coordinates(pair: GearPair, which: str, n_points: int, coordinate: str):
    """Normalised roll coordinate ds (Eqs. 15-16) of each row of a wheel's deviation
    matrix, shape (n_points,): "roll" linspace(0, 1, n); "radius" rows uniform in radius
    from the ICP to the tip; "reference" the same rows, the gear's flipped (row 0 at its tip)."""
    _checks.choice("coordinate", coordinate, PROFILE_COORDINATES)
    _checks.choice("which", which, ("pinion", "gear"))
    _checks.integer("n_points", n_points, 2, 100_000)
    x = jnp.linspace(0.0, 1.0, n_points)
    if coordinate == "roll":
        return x
    (rp0, rp1), (rg0, rg1), (sp0, sp1), (sg0, sg1) = _wheel_radii(pair)
    w = pair.wheel(which)
    r0, r1, s0, s1 = (rp0, rp1, sp0, sp1) if which == "pinion" else (rg0, rg1, sg0, sg1)
    r = r0 + x * (r1 - r0)
    ds = jnp.clip((jnp.sqrt(jnp.maximum(r**2 - w.r_base**2, 0.0)) - s0) / (s1 - s0), 0.0, 1.0)
    if coordinate == "reference" and which == "gear":
        ds = ds[::-1]
    return ds


def row_positions(pair: GearPair, lam, coordinate: str, path: str = "line_of_action"):
    """(u_pinion, u_gear) in [0, 1]: where the contact at path position lam (0 = pinion
    ICP and gear tip, 1 = pinion tip and gear ICP) sits on each wheel's deviation rows, as
    a fraction of the row span (row index / (n_points - 1)).

    "roll": the roll coordinate ds of the contact point (Eqs. 15-16) on that wheel;
    "radius": (r - r_ICP) / (r_tip - r_ICP) of the contact radius (GMS `path`);
    "reference": lam on both wheels (the group's model places its rows uniformly in time
    over the pair's contact, the gear's matrix stored flipped)."""
    _checks.choice("coordinate", coordinate, PROFILE_COORDINATES)
    lam = jnp.asarray(lam, jnp.float64)
    if coordinate == "reference":
        u = jnp.clip(lam, 0.0, 1.0)
        return u, u
    if coordinate == "roll":
        return profile_coordinates(pair, lam, path)
    from ..stiffness import contact_radii

    r_p, r_g = contact_radii(pair, jnp.clip(lam, 0.0, 1.0), path)
    (rp0, rp1), (rg0, rg1), _, _ = _wheel_radii(pair)
    return (jnp.clip((r_p - rp0) / (rp1 - rp0), 0.0, 1.0), jnp.clip((r_g - rg0) / (rg1 - rg0), 0.0, 1.0))


@typing.final
class ToothDeviations(eqx.Module):
    """Explicit per-tooth profile deviations of both wheels (a pytree; batchable).

    pinion: (..., n_points, z_p) [m]; gear: (..., n_points, z_g) [m]: column i is tooth i
    (the tooth of the pair that engages at mesh count m is m mod z on each wheel), rows
    along the profile in `coordinate` ("roll", "radius", "reference": module docstring).
    Positive = material added (more compression), as Eq. 17 and the group's model.
    f_Hbeta_pinion (..., z_p), f_Hbeta_gear (..., z_g) [m]: helix slope deviations (the
    offset f_Hbeta (zeta - 1/2) at axial fraction zeta; `ProfileErrorSpec.helix_slope`).
    Build with `tooth_deviations` (validated) or `deviations_from_errors`.
    """

    pinion: jax.Array
    gear: jax.Array
    f_Hbeta_pinion: jax.Array
    f_Hbeta_gear: jax.Array
    coordinate: str = eqx.field(static=True, default="roll")

    @property
    def n_points(self) -> int:
        return self.pinion.shape[-2]

    @property
    def z_p(self) -> int:
        return self.pinion.shape[-1]

    @property
    def z_g(self) -> int:
        return self.gear.shape[-1]

    @property
    def batch_shape(self) -> tuple:
        return tuple(self.pinion.shape[:-2])

    def starting_at(self, mesh_count: int) -> "ToothDeviations":
        """The same teeth relabelled so that column 0 of each matrix is the tooth of the
        pair engaging at integer mesh count `mesh_count` (e.g. the first mesh of a
        simulator's kept signal, settle_s x speed x z_p when that is a whole number:
        170 for 0.25 s at 40 rps on 17 teeth); the columns roll by mesh_count mod z."""
        m = _checks.integer("mesh_count", mesh_count, 0, None)
        return eqx.tree_at(lambda d: (d.pinion, d.gear, d.f_Hbeta_pinion, d.f_Hbeta_gear), self,
                           (jnp.roll(self.pinion, m, axis=-1), jnp.roll(self.gear, m, axis=-1),
                            jnp.roll(self.f_Hbeta_pinion, m, axis=-1), jnp.roll(self.f_Hbeta_gear, m, axis=-1)))

    def in_um(self) -> dict:
        """numpy arrays in um: pinion, gear, f_Hbeta_pinion, f_Hbeta_gear."""
        return {k: np.asarray(getattr(self, k)) * 1e6 for k in ("pinion", "gear", "f_Hbeta_pinion", "f_Hbeta_gear")}


_MAX_DEVIATION_M = 1e-3      # 1 mm: larger values are a unit mistake (deviations are um)


def _check_matrix(name: str, a, unit_factor: float, ndim=(2, 3)):
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers, got {type(a).__name__}") from None
    if arr.ndim not in ndim:
        raise ValueError(f"{name} must have {' or '.join(map(str, ndim))} dimensions "
                         f"(points along the profile x teeth{', with a leading batch axis' if 3 in ndim else ''}), "
                         f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} has non-finite values")
    arr = arr * unit_factor
    big = float(np.max(np.abs(arr))) if arr.size else 0.0
    if big > _MAX_DEVIATION_M:
        raise ValueError(f"{name}: |deviation| = {big:g} m is outside its valid range [0, 0.001] m "
                         f"(check unit=)")
    return arr


def tooth_deviations(pinion, gear, coordinate: str = "roll", unit: str = "m", f_Hbeta_pinion=None,
                     f_Hbeta_gear=None, geometry=None) -> ToothDeviations:
    """Validated `ToothDeviations` from arrays (numpy or jax, concrete).

    pinion: (n_points, z_p) or (B, n_points, z_p); gear: (n_points, z_g) or (B, n_points,
    z_g) — points along the profile x teeth, in `coordinate` ("roll": rows uniform in the
    normalised roll distance from the ICP to the tip; "radius": uniform in radius from
    the ICP to the tip; "reference": the group's model's matrices as applied, gear
    flipped); unit: "m" or "um". f_Hbeta_*: optional (z,) or (B, z) helix slope
    deviations, same unit. geometry: optional `GearPairConfig`/`GearPair` whose tooth
    counts the columns must match.
    """
    _checks.choice("coordinate", coordinate, PROFILE_COORDINATES)
    _checks.choice("unit", unit, ("m", "um"))
    f = 1e-6 if unit == "um" else 1.0
    p = _check_matrix("pinion", pinion, f)
    g = _check_matrix("gear", gear, f)
    if p.ndim != g.ndim or p.shape[:-2] != g.shape[:-2]:
        raise ValueError(f"pinion and gear must have the same batch shape, got {p.shape} and {g.shape}")
    if p.shape[-2] != g.shape[-2]:
        raise ValueError(f"gear has {g.shape[-2]} points along the profile, pinion {p.shape[-2]}; "
                         f"both wheels need the same number")
    if not 2 <= p.shape[-2] <= 100_000:
        raise ValueError(f"pinion: n_points = {p.shape[-2]} is outside its valid range [2, 100000]")
    for name, a in (("pinion", p), ("gear", g)):
        if a.shape[-1] < 6:
            raise ValueError(f"{name}: {a.shape[-1]} teeth (columns) is outside its valid range [6, inf)")
    if geometry is not None:
        z_p, z_g, *_ = _geometry_numbers(geometry)
        if (p.shape[-1], g.shape[-1]) != (z_p, z_g):
            raise ValueError(f"pinion/gear have {p.shape[-1]}/{g.shape[-1]} teeth (columns); the geometry "
                             f"has {z_p}/{z_g}")
    batch = p.shape[:-2]
    hb = []
    for name, h, z in (("f_Hbeta_pinion", f_Hbeta_pinion, p.shape[-1]), ("f_Hbeta_gear", f_Hbeta_gear, g.shape[-1])):
        if h is None:
            hb.append(np.zeros(batch + (z,)))
            continue
        a = _check_matrix(name, h, f, ndim=(1, 2))
        if a.shape != batch + (z,):
            raise ValueError(f"{name} must have shape {batch + (z,)}, got {a.shape}")
        hb.append(a)
    return ToothDeviations(pinion=jnp.asarray(p), gear=jnp.asarray(g), f_Hbeta_pinion=jnp.asarray(hb[0]),
                           f_Hbeta_gear=jnp.asarray(hb[1]), coordinate=coordinate)


def deviations_from_errors(errors: ProfileErrors, geometry, coordinate: str = "roll") -> ToothDeviations:
    """Eq. 14 of a draw sampled at the rows of `coordinate` (n_points = the draw's
    n_profile; the random term's value i sits at row i, as the group's model's matrices),
    with the draw's scale factors applied. Traceable in errors (vmap over draws)."""
    _checks.choice("coordinate", coordinate, PROFILE_COORDINATES)
    if not isinstance(errors, ProfileErrors):
        raise ValueError(f"errors must be ProfileErrors, got {type(errors).__name__}")
    pair = geometry.to_runtime() if isinstance(geometry, GearPairConfig) else geometry
    _geometry_numbers(pair)
    return _from_errors_jit(errors, pair, coordinate)


@eqx.filter_jit
def _from_errors_jit(errors, pair, coordinate):
    mats = []
    for which in ("pinion", "gear"):
        w = errors.wheel(which)
        npf = w.random.shape[-1]
        ds = row_coordinates(pair, which, npf, coordinate)
        rnd = w.random[..., ::-1] if (coordinate == "reference" and which == "gear") else w.random
        e = (errors.scale_f_Ha * w.f_Ha[..., None] * ds
             + errors.scale_f_f * 0.5 * w.f_f[..., None] * jnp.sin(2.0 * jnp.pi * w.n[..., None] * ds
                                                                   + w.phase[..., None])
             + errors.scale_random * rnd)                 # (z, n_points)
        mats.append(jnp.swapaxes(e, -1, -2))
    return ToothDeviations(pinion=mats[0], gear=mats[1], f_Hbeta_pinion=errors.pinion.f_Hbeta,
                           f_Hbeta_gear=errors.gear.f_Hbeta, coordinate=coordinate)


def _read_csv(path: Path, name: str) -> np.ndarray:
    if not path.is_file():
        raise ValueError(f"{name}: file {path} does not exist")
    try:
        return np.loadtxt(path, delimiter=",", ndmin=2)
    except ValueError as exc:
        raise ValueError(f"{name}: {path} is not a numeric CSV ({exc})") from None


def load_deviations(path, gear=None, coordinate: Optional[str] = None, unit: Optional[str] = None,
                    geometry=None) -> ToothDeviations:
    """Read explicit deviations from a file (validated; see `tooth_deviations`).

    - `.npz`: arrays `pinion`, `gear` [m] (or `pinion_um`, `gear_um` [um]), a string
      `coordinate` ("roll", "radius" or "reference"), optional `f_Hbeta_pinion[_um]`,
      `f_Hbeta_gear[_um]` (the format `save_deviations` writes);
    - the group's model's CSV pair: `<case>_errs_in_um.csv` (pinion, 100 x z_p um); the
      gear's `<case>_errs_out_um.csv` is read from beside it (coordinate "reference",
      unit "um" unless given);
    - any two CSVs: path = the pinion's, gear = the gear's (rows along the profile,
      columns teeth), with coordinate and unit given (defaults "roll", "um").
    """
    path = Path(path)
    if path.suffix == ".npz":
        if gear is not None:
            raise ValueError("gear: not used with an .npz file (it holds both wheels)")
        if not path.is_file():
            raise ValueError(f"deviations: file {path} does not exist")
        with np.load(path, allow_pickle=False) as z:
            keys = set(z.files)
            if {"pinion", "gear"} <= keys:
                sfx, u = "", "m"
            elif {"pinion_um", "gear_um"} <= keys:
                sfx, u = "_um", "um"
            else:
                raise ValueError(f"deviations: {path} must hold arrays pinion and gear [m] or pinion_um and "
                                 f"gear_um [um]; it has {', '.join(sorted(keys)) or 'none'}")
            if unit is not None and unit != u:
                raise ValueError(f"unit = {unit!r} contradicts the file's arrays (in {u})")
            coord = str(z["coordinate"]) if "coordinate" in keys else None
            if coordinate is not None and coord is not None and coordinate != coord:
                raise ValueError(f"coordinate = {coordinate!r} contradicts the file's {coord!r}")
            coord = coordinate or coord
            if coord is None:
                raise ValueError(f"deviations: {path} has no coordinate; give coordinate= "
                                 f"({', '.join(PROFILE_COORDINATES)})")
            get = lambda k: z[k] if k in keys else None
            return tooth_deviations(z["pinion" + sfx], z["gear" + sfx], coord, u, get("f_Hbeta_pinion" + sfx),
                                    get("f_Hbeta_gear" + sfx), geometry)
    if path.suffix != ".csv":
        raise ValueError(f"deviations: {path} must be an .npz or a .csv file")
    if gear is None:
        if not path.name.endswith("_errs_in_um.csv"):
            raise ValueError(f"deviations: give gear= for {path} (or name the group's model's "
                             f"<case>_errs_in_um.csv, whose gear file <case>_errs_out_um.csv sits beside it)")
        gear = path.with_name(path.name[: -len("_errs_in_um.csv")] + "_errs_out_um.csv")
        coordinate = coordinate or "reference"
    p = _read_csv(path, "pinion")
    g = _read_csv(Path(gear), "gear")
    return tooth_deviations(p, g, coordinate or "roll", unit or "um", geometry=geometry)


def save_deviations(path, deviations: ToothDeviations) -> Path:
    """Write deviations to an .npz (um arrays and the coordinate) atomically."""
    from ..._io import write_npz

    if not isinstance(deviations, ToothDeviations):
        raise ValueError(f"deviations must be ToothDeviations, got {type(deviations).__name__}")
    a = deviations.in_um()
    return write_npz(path, pinion_um=a["pinion"], gear_um=a["gear"], f_Hbeta_pinion_um=a["f_Hbeta_pinion"],
                     f_Hbeta_gear_um=a["f_Hbeta_gear"], coordinate=np.asarray(deviations.coordinate))
