"""Random draws of Eq. 14: `WheelErrors`, `ProfileErrors`, `draw_profile_errors` (and its
hashable arguments) and the error of a tooth at a roll coordinate."""
from __future__ import annotations

import dataclasses
import typing

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..tolerances import ProfileTolerances
from ._spec import ProfileErrorSpec, _geometry_numbers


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
