"""Explicit (measured or replayed) deviations: `ToothDeviations`, built from arrays, from a
draw at its rows, or read from and written to files."""
from __future__ import annotations

import typing
from pathlib import Path
from typing import Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ... import _checks
from ..geometry import GearPairConfig
from ._coordinates import row_coordinates
from ._draws import ProfileErrors
from ._spec import PROFILE_COORDINATES, _geometry_numbers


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
