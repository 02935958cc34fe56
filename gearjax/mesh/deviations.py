"""Random per-tooth profile errors (paper Sec. 2.6, Eqs. 14-17).

For each tooth of each wheel (model-notes Sec. 3; refdigest Sec. 6, genSurfQualityErrs):

    e(ds) = f_Ha ds + (f_f / 2) sin(2 pi n ds + phi) + Err rand(ds)        (Eq. 14)

with ds in [0, 1] the normalised roll coordinate of the contact point on that wheel,
0 at its initial contact point (ICP) and 1 at its tip:

    s = sqrt(r^2 - r_b^2),  ds = (s - s_ICP) / (s_tip - s_ICP)              (Eqs. 15, 16)

and the mesh error e = e_pinion + e_gear (Eq. 17). Per tooth, f_Ha, f_f and n are drawn
uniform on nominal * [1 - scatter, 1 + scatter] (scatter 0.1), phi uniform on [-pi, pi],
and rand(ds) iid uniform on [-1, 1] at n_profile points uniform in ds (linear between
points; the reference samples uniformly in radius instead, a minor difference). The
nominal n is 2.5 for fewer than 20 teeth, else 3.5 (the reference's rule of thumb).
Errors are constant along the face width. All stored values are in metres.
"""
from __future__ import annotations

import dataclasses
import math
import typing
from typing import Optional, Union

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .geometry import GearPair, GearPairConfig
from .tolerances import SOURCES, ProfileTolerances, profile_tolerances

__all__ = ["ProfileErrorSpec", "WheelErrors", "ProfileErrors", "draw_profile_errors", "e_wheel",
           "wheel_profiles", "profile_coordinates", "check_key", "ideal_profile_errors"]

_GRADE_RANGE = {"bgu": (0, 12), "iso1328-2013": (1, 11), "iso1328-1995": (0, 12)}


def _is_traced_number(v) -> bool:
    return isinstance(v, jax.Array) and getattr(v, "shape", None) == ()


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

    @classmethod
    def ideal(cls) -> "ProfileErrorSpec":
        """Ideal gears: no profile errors (grade 0 of the reference's table)."""
        return cls(grade=0, source="bgu")

    @property
    def is_ideal(self) -> bool:
        """True when every term of Eq. 14 is zero for any geometry."""
        if self.grade == 0 and self.f_Ha_um is None and self.f_f_um is None and self.random_amplitude_um is None:
            return True
        return all(v == 0 for v in (self.f_Ha_um, self.f_f_um, self.random_amplitude_um))

    def n_cycles_for(self, z: int, which: str) -> float:
        """Nominal sine cycles n of a wheel with z teeth."""
        nc = self.n_cycles
        if nc is None:
            return 2.5 if z < 20 else 3.5           # reference rule of thumb (refdigest Sec. 6)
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
    random: (z, n_profile) [m], the random term at ds = linspace(0, 1, n_profile).
    """

    f_Ha: jax.Array
    f_f: jax.Array
    n: jax.Array
    phase: jax.Array
    random: jax.Array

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
                       random=jnp.zeros((z, n_profile), jnp.float64))


def _wheel_from_uniform(u, tol: ProfileTolerances, n_nom: float, scatter: float) -> WheelErrors:
    """Per-tooth parameters from u, shape (4 + n_profile, z), uniform on [-1, 1)."""
    s = scatter
    return WheelErrors(
        f_Ha=tol.f_Ha_um * 1e-6 * (1.0 + s * u[0]),      # uniform on nominal * [1 - s, 1 + s]
        f_f=tol.f_f_um * 1e-6 * (1.0 + s * u[1]),
        n=n_nom * (1.0 + s * u[2]),
        phase=jnp.pi * u[3],                             # uniform on [-pi, pi)
        random=tol.random_amplitude_um * 1e-6 * u[4:].T)  # iid uniform on [-Err, Err)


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
    key = check_key(key)
    if not isinstance(spec, ProfileErrorSpec):
        raise ValueError(f"spec must be a ProfileErrorSpec, got {type(spec).__name__}")
    z_p, z_g, *_ = _geometry_numbers(geometry)
    tol_p, tol_g = spec.tolerances(geometry)
    n_p, n_g = spec.n_cycles_for(z_p, "pinion"), spec.n_cycles_for(z_g, "gear")
    sc = _scales(spec, scales)
    static = dataclasses.replace(spec, scale_f_Ha=1.0, scale_f_f=1.0, scale_random=1.0)
    return _draw_jit(key, sc, z_p, z_g, tol_p, tol_g, n_p, n_g, static)


@eqx.filter_jit
def _draw_jit(key, scales, z_p, z_g, tol_p, tol_g, n_p, n_g, spec):
    sa, sb, sc = scales
    if spec.is_ideal or (tol_p.is_zero and tol_g.is_zero):
        return ProfileErrors(pinion=_zeros_wheel(z_p, spec.n_profile, n_p),
                             gear=_zeros_wheel(z_g, spec.n_profile, n_g),
                             scale_f_Ha=sa, scale_f_f=sb, scale_random=sc)
    # one uniform draw for both wheels (columns: pinion teeth, then gear teeth); a single
    # 1-D threefry call keeps the XLA compile short. Deterministic in the key.
    n_u = (4 + spec.n_profile) * (z_p + z_g)
    u = jax.random.uniform(key, (n_u,), jnp.float64, -1.0, 1.0).reshape(4 + spec.n_profile, z_p + z_g)
    return ProfileErrors(pinion=_wheel_from_uniform(u[:, :z_p], tol_p, n_p, spec.scatter),
                         gear=_wheel_from_uniform(u[:, z_p:], tol_g, n_g, spec.scatter),
                         scale_f_Ha=sa, scale_f_f=sb, scale_random=sc)


def e_wheel(errors: ProfileErrors, wheel: str, tooth, ds):
    """Eq. 14: profile error [m] of `tooth` of `wheel` ("pinion"/"gear") at normalised
    roll coordinate ds (clipped to [0, 1]); tooth (int array) and ds broadcast."""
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
    from .stiffness import contact_radii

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
