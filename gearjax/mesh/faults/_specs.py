"""Tooth faults through the slices: missing tooth, breakage (chipping), face fault (spall),
tooth destruction, root crack; the faulty GMS over the fault's period and the fault's
displacement force.

Every fault is a validated, frozen config in customary units (mm, um, deg; fractions of
the contact span) on one tooth of one wheel. What it does to the model follows the
paper's slice picture (Cohen et al. 2024, Secs. 2.2-2.5): each slice of the face is a
spur tooth section with its own potential-energy compliance (Eqs. 6-11), so a fault
changes exactly the slices (here: axial strips of the face) it covers, in two ways:

- **contact**: where the flank is gone at the contact point (a missing tooth, the part
  of a tooth above a breakage plane, a recess deeper than the mesh deflection) the
  slice carries no load: its stiffness is 0 while its contact point lies there;
- **section**: the bending, shear and axial integrals (Eqs. 8-10) of a slice loaded
  beyond a recess, or over a cracked root, use the reduced section thickness
  (thickness = back flank half-thickness + what is left of the loaded flank; I = t^3/12
  per unit width); Hertz (Eq. 7) and the fillet foundation (Eq. 11) are those of the
  healthy slice;
- **profile deviation**: a recess whose slices stay in contact (`contact="kept"`) is a
  deviation from the involute e = -d_n (d_n the recess depth normal to the flank; e < 0
  is missing material, the sign convention of `gearjax.mesh.deviations`), and adds the
  force sum_n k_n e_n along the line of action (paper Sec. 2.6, Eq. 17's force path).

Coordinates. On each wheel a profile position u runs in tooth-axis height x from 0 at
that wheel's first contact point (its lowest contact radius) to 1 at its tip: the
convention of the group's spur model for its fault definitions (the "contact length"
counted from the first contact point; tests/data/bgu-spur/README.md, section
"Replayable profile errors, single terms, and faults"). Axial positions z [mm] run from
0 at the face end that enters the contact first (for a helical pair: the leading
slice, `stiffness.py`) to the face width W. Tooth numbers are 0-based; at mesh count 0
(tau = 0) pinion tooth 0 and gear tooth 0 engage, so pair q (engaging at mesh q) is
pinion tooth q mod z_p with gear tooth q mod z_g.

Smooth in the fault sizes: the lost-contact masks are cell averages on the fault
table's profile grid and strip averages across the face, so the GMS (and a simulated
signal) is continuous, piecewise smooth, in every continuous size (spall length, depth,
band edges, breakage extent/height, crack depth), and `jax.grad` through it agrees
with finite differences (tests/test_faults.py).

Fault models and their sources:
- `MissingTooth`: the tooth carries no load at all.
- `ToothBreakage(height_mm, extent_mm, tip_loss_mm)`: a plane cut from the tip corner
  at z = 0: the slice at z < extent is truncated height (1 - z / extent) below the tip;
  tip_loss_mm: tip height lost over the whole face (the group's model loses it on every
  slice; docs/faults.md). A truncated slice keeps its section below the cut.
- `FaceFault(start, end, depth_coef | depth_um, band_mm)`: a circular cut in the flank
  between the profile points at u = start and u = end (chord c), depth coefficient d:
  radius c (d + 1/d) / 4, so the depth (sagitta) is d c / 2 (the group's model's
  definition); over a band of the face width (a spall, `band_mm=(z0, z1)`) or the whole
  width (`band_mm=None`, a through-face fault).
- `ToothDestruction(start, end)`: the involute replaced by the straight chord between
  u = start and u = end (the group's model's straight cut, no offset, no noise).
- `RootCrack(depth_mm, angle_deg, depth_end_mm)`: a straight crack from the loaded
  flank at the base circle (where the involute meets the fillet) at angle v to the
  tooth's centre line, depth q (linear across the face from depth_mm at z = 0 to
  depth_end_mm at z = W when given: a crack front across the slices). Cracked section
  of Wu, Zuo & Parey (J. Sound Vib. 2008, 317:608-624, "Simulation of spur gear
  dynamics and estimation of fault growth"; also Chen & Shao 2011): the loaded side's
  half-thickness is h_q = h_c - q sin(v) (h_c the half-thickness at the crack's start)
  from the crack's start x_c0 up to the crack tip's height g_c = x_c0 + q cos(v) (Wu et
  al.'s tooth begins at the base circle; below it, in the fillet, and above g_c the section
  is intact, so depth -> 0 is the healthy tooth). A crack reaching the centre line
  (h_q <= 0) is refused.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from typing import Optional, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ... import _checks
from ..geometry import GearPair, GearPairConfig
from ..gms import gms_cycle
from ..profile import involute_point, tooth_profile
from ..stiffness import (GMSOptions, contact_radii, default_n_pairs, hertz_stiffness_per_width, load_moments,
                        mesh_stiffness, n_slices_for, paper_slices, single_pair_stiffness, slice_compliances,
                        stiffness_table)

__all__ = ["MissingTooth", "ToothBreakage", "FaceFault", "ToothDestruction", "RootCrack", "FAULT_TYPES",
           "parse_fault", "fault_spec", "check_faults", "fault_period", "FaultyGMS", "faulty_gms",
           "faulty_gms_at", "FaultTables", "fault_tables", "FaultForce", "fault_force", "fault_label", "with_sizes",
           "FaultSliceMap", "fault_slice_maps", "through_bgu_displacement", "bgu_line_of_action"]

WHEELS = ("pinion", "gear")


def _wheel_tooth(obj):
    _checks.choice("wheel", obj.wheel, WHEELS)
    object.__setattr__(obj, "tooth", _checks.integer("tooth", obj.tooth, 0, 100_000))


def _fraction_pair(obj, lo_name="start", hi_name="end"):
    lo = _checks.number(lo_name, getattr(obj, lo_name), 0.0, 1.0, note="fraction of the contact span")
    hi = _checks.number(hi_name, getattr(obj, hi_name), lo, 1.0, lo_open=True,
                        note=f"fraction of the contact span, above {lo_name}")
    object.__setattr__(obj, lo_name, lo)
    object.__setattr__(obj, hi_name, hi)


def _check_tooth(wheel: str, tooth, cfg: GearPairConfig):
    z = cfg.teeth_pinion if wheel == "pinion" else cfg.teeth_gear
    _checks.integer("tooth", tooth, 0, z - 1, note=f"the {wheel} has {z} teeth, numbered from 0")


def _check_tooth_against(f, cfg: GearPairConfig):
    _check_tooth(f.wheel, f.tooth, cfg)


@dataclasses.dataclass(frozen=True)
class MissingTooth:
    """A missing tooth (wheel "pinion" or "gear", tooth number from 0)."""

    wheel: str = "gear"
    tooth: int = 0
    kind = "missing"

    def __post_init__(self):
        _wheel_tooth(self)

    def check_against(self, cfg: GearPairConfig) -> None:
        _check_tooth_against(self, cfg)

    def severity(self) -> dict:
        return {}


@dataclasses.dataclass(frozen=True)
class ToothBreakage:
    """Tooth breakage / chipping: a plane cut from the tip corner at z = 0.

    height_mm: tooth height removed at the z = 0 face end [mm] (the cut's extent along the
    tooth height); extent_mm: its extent along the face width [mm]; tip_loss_mm: tip height
    lost over the whole face [mm] (0 = none; the group's model's "tip loss").

    model: "slices" (default; the paper's independent slices, Eq. 5: a slice whose contact
    point lies above the cut carries nothing, the others are whole) or "beam" (the group's
    spur model's convention, `bgu_spur_17_38` comparisons: the tooth stays one beam whose
    width W_x(x) = W - z_cut(x) shrinks above the chip edge; its bending, shear and axial
    integrals use W_x(x), and Hertz and the fillet foundation of both wheels use the width
    at the contact point W_x(x_c); docs/faults.md)."""

    wheel: str = "gear"
    tooth: int = 0
    height_mm: float = 5.0
    extent_mm: float = 12.0
    tip_loss_mm: float = 0.0
    model: str = "slices"
    kind = "breakage"

    def __post_init__(self):
        _wheel_tooth(self)
        _checks.choice("model", self.model, ("slices", "beam"))
        object.__setattr__(self, "height_mm", _checks.number("height_mm", self.height_mm, 0.0, None, lo_open=True,
                                                             unit="mm"))
        object.__setattr__(self, "extent_mm", _checks.number("extent_mm", self.extent_mm, 0.0, None, lo_open=True,
                                                             unit="mm"))
        object.__setattr__(self, "tip_loss_mm", _checks.number("tip_loss_mm", self.tip_loss_mm, 0.0, None,
                                                               unit="mm"))

    def check_against(self, cfg: GearPairConfig) -> None:
        _check_tooth_against(self, cfg)
        h = (cfg.addendum_coef + cfg.dedendum_coef) * cfg.module_mm
        _checks.number("height_mm", self.height_mm, 0.0, round(h, 6), lo_open=True, unit="mm",
                       note="no more than the tooth height")
        _checks.number("extent_mm", self.extent_mm, 0.0, cfg.face_width_mm, lo_open=True, unit="mm",
                       note="within the face width")
        _checks.number("tip_loss_mm", self.tip_loss_mm, 0.0, round(h, 6), unit="mm",
                       note="no more than the tooth height")

    def severity(self) -> dict:
        return {"height_mm": self.height_mm, "extent_mm": self.extent_mm, "tip_loss_mm": self.tip_loss_mm}


@dataclasses.dataclass(frozen=True)
class FaceFault:
    """Face fault (spall, pit): a circular cut in the flank between the profile positions
    start and end (fractions of the contact span from the first contact point), with
    depth coefficient depth_coef in (0, 1] (1 = half circle) or the depth depth_um [um]
    of the circle below the chord between the two edges (one of the two; the recess below
    the flank is deeper by the flank's bulge over that chord, as in the group's model);
    band_mm = (z0, z1) [mm] across the face (None = the whole width, a
    through-face fault). contact: "lost" (default: the recessed slices carry no load while
    their contact point is in the cut; right when the depth exceeds the mesh deflection,
    ~10-30 um), "kept" (they stay in contact, and the recess is a profile deviation) or,
    for a through-face fault on a spur pair, "bgu" (the group's spur model's convention,
    for `bgu_spur_17_38` comparisons: sections as "kept", and instead of the recess the
    displacement -h (1 - cos 2 pi rho) / 2 times the whole mesh stiffness while the faulted
    pair's contact crosses the cut, rho its fraction of that crossing, h the healthy
    flanks' bulge over the cut's chord on both wheels; `through_bgu_displacement`,
    docs/faults.md)."""

    wheel: str = "gear"
    tooth: int = 0
    start: float = 0.2
    end: float = 0.8
    depth_coef: Optional[float] = None
    depth_um: Optional[float] = None
    band_mm: Optional[tuple] = None
    contact: str = "lost"
    kind = "spall"

    def __post_init__(self):
        _wheel_tooth(self)
        _fraction_pair(self)
        if (self.depth_coef is None) == (self.depth_um is None):
            raise ValueError("depth_coef or depth_um: give exactly one (depth_coef in (0, 1], depth_um > 0 um)")
        if self.depth_coef is not None:
            object.__setattr__(self, "depth_coef", _checks.number("depth_coef", self.depth_coef, 0.0, 1.0,
                                                                  lo_open=True))
        else:
            object.__setattr__(self, "depth_um", _checks.number("depth_um", self.depth_um, 0.0, None,
                                                                lo_open=True, unit="um"))
        if self.band_mm is not None:
            b = tuple(self.band_mm) if isinstance(self.band_mm, (tuple, list)) else None
            if b is None or len(b) != 2:
                raise ValueError(f"band_mm = {self.band_mm!r} must be (z0, z1) [mm] or None (through the face)")
            z0 = _checks.number("band_mm[0]", b[0], 0.0, None, unit="mm")
            z1 = _checks.number("band_mm[1]", b[1], z0, None, lo_open=True, unit="mm", note="above band_mm[0]")
            object.__setattr__(self, "band_mm", (z0, z1))
        _checks.choice("contact", self.contact, ("lost", "kept", "bgu"))
        if self.contact == "bgu" and self.band_mm is not None:
            raise ValueError("contact = 'bgu' is the group's through-face convention: give band_mm = None "
                             "(through the face), or contact 'lost' or 'kept' for a spall")

    def check_against(self, cfg: GearPairConfig) -> None:
        _check_tooth_against(self, cfg)
        if self.contact == "bgu" and cfg.helix_angle_deg != 0.0:
            raise ValueError(f"contact = 'bgu' (the group's spur through-face convention) needs a spur pair; "
                             f"helix_angle_deg = {cfg.helix_angle_deg:g} (use 'lost' or 'kept')")
        if self.band_mm is not None:
            _checks.number("band_mm[1]", self.band_mm[1], self.band_mm[0], cfg.face_width_mm, lo_open=True,
                           unit="mm", note="within the face width")
        if self.depth_um is not None:
            # the depth must stay within the tooth's half-thickness at the chord
            pair = cfg.to_runtime()
            geo = _wheel_geometry(pair, self.wheel, GMSOptions(), 65)
            xs, xe = (geo["x_first"] + u * (geo["x_tip"] - geo["x_first"]) for u in (self.start, self.end))
            yh = float(np.min(np.interp([xs, xe], np.asarray(geo["prof"].x), np.asarray(geo["prof"].y))))
            c = _chord(geo, xs, xe)
            hi = min(float(c) / 2.0, yh) * 1e6
            _checks.number("depth_um", self.depth_um, 0.0, round(hi, 3), lo_open=True, unit="um",
                           note="no deeper than half the cut's chord nor the tooth's half-thickness")

    @property
    def through(self) -> bool:
        return self.band_mm is None

    def severity(self) -> dict:
        out = {"start": self.start, "end": self.end}
        if self.depth_coef is not None:
            out["depth_coef"] = self.depth_coef
        else:
            out["depth_um"] = self.depth_um
        if self.band_mm is not None:
            out["band_z0_mm"], out["band_z1_mm"] = self.band_mm
        return out


@dataclasses.dataclass(frozen=True)
class ToothDestruction:
    """Tooth destruction: the involute replaced by the straight chord between the profile
    positions start and end (fractions of the contact span), over the whole face. contact:
    "kept" (default, as the group's model: a shallow cut, tens of um) or "lost"."""

    wheel: str = "gear"
    tooth: int = 0
    start: float = 3.0 / 14.0
    end: float = 13.0 / 14.0
    contact: str = "kept"
    kind = "destruction"

    def __post_init__(self):
        _wheel_tooth(self)
        _fraction_pair(self)
        _checks.choice("contact", self.contact, ("lost", "kept"))

    def check_against(self, cfg: GearPairConfig) -> None:
        _check_tooth_against(self, cfg)

    band_mm = None
    through = True

    def severity(self) -> dict:
        return {"start": self.start, "end": self.end}


@dataclasses.dataclass(frozen=True)
class RootCrack:
    """Root crack: depth_mm [mm] at angle angle_deg [deg] to the tooth's centre line,
    starting on the loaded flank at the base circle; depth_end_mm: depth at z = W (linear
    across the face; None = constant)."""

    wheel: str = "gear"
    tooth: int = 0
    depth_mm: float = 1.0
    angle_deg: float = 45.0
    depth_end_mm: Optional[float] = None
    kind = "crack"

    def __post_init__(self):
        _wheel_tooth(self)
        object.__setattr__(self, "depth_mm", _checks.number("depth_mm", self.depth_mm, 0.0, None, unit="mm"))
        object.__setattr__(self, "angle_deg", _checks.number("angle_deg", self.angle_deg, 0.0, 90.0,
                                                             lo_open=True, hi_open=True, unit="deg"))
        object.__setattr__(self, "depth_end_mm", _checks.number("depth_end_mm", self.depth_end_mm, 0.0, None,
                                                                unit="mm", optional=True))
        if self.depth_mm == 0 and not self.depth_end_mm:
            raise ValueError("depth_mm = 0 is outside its valid range (0, inf) mm (with no depth_end_mm)")

    def check_against(self, cfg: GearPairConfig) -> None:
        _check_tooth_against(self, cfg)
        pair = cfg.to_runtime()
        prof = tooth_profile(pair, self.wheel)
        h_c = float(np.interp(float(prof.x_base), np.asarray(prof.x), np.asarray(prof.y)))
        q_max = h_c / math.sin(math.radians(self.angle_deg)) * 1e3
        for name in ("depth_mm", "depth_end_mm"):
            v = getattr(self, name)
            if v is not None:
                _checks.number(name, v, 0.0, round(q_max, 4), hi_open=True, unit="mm",
                               note=f"the crack must not reach the centre line: q sin(angle) < {h_c * 1e3:.4g} mm")

    def severity(self) -> dict:
        return {"depth_mm": self.depth_mm, "angle_deg": self.angle_deg,
                "depth_end_mm": self.depth_mm if self.depth_end_mm is None else self.depth_end_mm}


FAULT_TYPES = {"missing": MissingTooth, "breakage": ToothBreakage, "spall": FaceFault, "face": FaceFault,
               "through": FaceFault, "destruction": ToothDestruction, "crack": RootCrack}


def with_sizes(fault, **sizes):
    """A copy of `fault` with some sizes replaced WITHOUT validation, for tracing: e.g.
    `with_sizes(spall, depth_um=tracer)` inside a function that `jax.grad` differentiates
    (validate the nominal fault with `check_faults` first)."""
    import copy

    names = {f.name for f in dataclasses.fields(fault)}
    bad = set(sizes) - names
    if bad:
        raise ValueError(f"with_sizes: unknown field(s) {', '.join(sorted(bad))} of {type(fault).__name__}")
    out = copy.copy(fault)
    for k, v in sizes.items():
        object.__setattr__(out, k, v)
    return out


def fault_label(f) -> dict:
    """Labels of a fault (type, wheel, tooth, each severity parameter), plain values."""
    kind = f.kind if not (isinstance(f, FaceFault) and f.through) else "through_face"
    return {"type": kind, "wheel": f.wheel, "tooth": f.tooth, **f.severity()}


def parse_fault(spec: str, geometry: Optional[GearPairConfig] = None):
    """One fault from a compact spec `TYPE:key=value,...`, e.g.
    `spall:wheel=gear,tooth=0,start=0.2,end=0.8,depth_um=50,band_mm=0:2`,
    `missing:tooth=3`, `breakage:height_mm=5,extent_mm=12,tip_loss_mm=3`,
    `through:start=0.2,end=0.8,depth_coef=0.5`, `destruction:start=0.214,end=0.929`,
    `crack:depth_mm=1.5,angle_deg=45[,depth_end_mm=0.5]`. ValueError (one line) otherwise,
    also for a key given twice. With `geometry`, the tooth is checked against its wheel's
    teeth first (the message quotes that wheel's range)."""
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"fault spec {spec!r} is empty; expected TYPE:key=value,... with TYPE one of: "
                         f"{', '.join(sorted(FAULT_TYPES))}")
    head, _, rest = spec.strip().partition(":")
    kind = head.strip().lower()
    if kind not in FAULT_TYPES:
        raise ValueError(f"fault type {head!r} is unknown; valid: {', '.join(sorted(FAULT_TYPES))}")
    cls = FAULT_TYPES[kind]
    fields = {f.name for f in dataclasses.fields(cls)}
    kw = {}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, eq, val = item.partition("=")
        key = key.strip()
        if not eq or not val.strip():
            raise ValueError(f"fault spec {spec!r}: {item!r} is not key=value")
        if key not in fields:
            raise ValueError(f"fault spec {spec!r}: unknown key {key!r} for {kind}; valid: "
                             f"{', '.join(sorted(fields))}")
        if key in kw:
            raise ValueError(f"fault spec {spec!r}: key {key!r} is given twice; give each key once")
        val = val.strip()
        if key in ("wheel", "contact", "model"):
            kw[key] = val
        elif key == "band_mm":
            parts = val.split(":")
            if len(parts) != 2:
                raise ValueError(f"fault spec {spec!r}: band_mm={val!r} must be z0:z1 [mm]")
            kw[key] = tuple(_num(spec, key, p) for p in parts)
        elif key == "tooth":
            kw[key] = _num(spec, key, val)
        else:
            kw[key] = _num(spec, key, val)
    if kind == "through":
        if "band_mm" in kw:
            raise ValueError(f"fault spec {spec!r}: a through-face fault has no band_mm (use spall)")
    elif kind in ("spall", "face") and "band_mm" not in kw:
        raise ValueError(f"fault spec {spec!r}: a spall needs band_mm=z0:z1 [mm] (or use through)")
    if cls is FaceFault and "depth_coef" not in kw and "depth_um" not in kw:
        raise ValueError(f"fault spec {spec!r}: give depth_coef (0, 1] or depth_um [um]")
    if geometry is not None and "tooth" in kw:
        wheel = kw.get("wheel", next(f.default for f in dataclasses.fields(cls) if f.name == "wheel"))
        if wheel in WHEELS:
            _check_tooth(wheel, kw["tooth"], geometry)
    return cls(**kw)


def _num(spec, key, val):
    try:
        v = float(val)
    except ValueError:
        raise ValueError(f"fault spec {spec!r}: {key}={val!r} is not a number") from None
    return int(v) if key == "tooth" and v.is_integer() else v


def fault_spec(f) -> str:
    """The compact spec of a fault (inverse of `parse_fault`)."""
    kind = "through" if isinstance(f, FaceFault) and f.through else f.kind
    items = [f"wheel={f.wheel}", f"tooth={f.tooth}"]
    for fld in dataclasses.fields(f):
        if fld.name in ("wheel", "tooth"):
            continue
        v = getattr(f, fld.name)
        if v is None:
            continue
        items.append(f"band_mm={v[0]:g}:{v[1]:g}" if fld.name == "band_mm" else f"{fld.name}={v if isinstance(v, str) else repr(float(v))}")
    return f"{kind}:" + ",".join(items)


def check_faults(cfg: GearPairConfig, faults) -> tuple:
    """Validate a list of faults against the geometry (ValueError naming the field)."""
    if faults is None:
        return ()
    if not isinstance(faults, (list, tuple)):
        faults = (faults,)
    out = []
    for f in faults:
        if isinstance(f, str):
            f = parse_fault(f, cfg)
        if not isinstance(f, tuple(set(FAULT_TYPES.values()))):
            raise ValueError(f"faults: {f!r} is not a fault config (MissingTooth, ToothBreakage, FaceFault, "
                             f"ToothDestruction, RootCrack) nor a spec string")
        f.check_against(cfg)
        out.append(f)
    seen = {}
    for f in out:
        key = (f.wheel, f.tooth)
        kinds = seen.setdefault(key, [])
        for group in (("spall", "destruction"), ("crack",)):
            if f.kind in group and any(k in group for k in kinds):
                raise ValueError(f"faults: {f.wheel} tooth {f.tooth} has two faults of kind "
                                 f"{'/'.join(group)}; give at most one recess and one crack per tooth")
        kinds.append(f.kind)
    for f in out:
        if getattr(f, "contact", None) == "bgu" and "crack" in seen[(f.wheel, f.tooth)]:
            raise ValueError(f"faults: {f.wheel} tooth {f.tooth}: contact = 'bgu' (the group's through-face "
                             f"convention) cannot be combined with a root crack on the same tooth")
    return tuple(out)


def fault_period(cfg: GearPairConfig, faults) -> int:
    """Period [mesh cycles] of the faulty GMS: z_g for gear faults only, z_p for pinion
    faults only, lcm(z_p, z_g) (the hunting period) when both wheels are faulted."""
    wheels = {f.wheel for f in faults}
    if not wheels:
        return 1
    if wheels == {"gear"}:
        return cfg.teeth_gear
    if wheels == {"pinion"}:
        return cfg.teeth_pinion
    return math.lcm(cfg.teeth_pinion, cfg.teeth_gear)


# ---------------------------------------------------------------------------- geometry
def _wheel_geometry(pair: GearPair, which: str, options: GMSOptions, n_f: int) -> dict:
    """The fine profile grid of one wheel's contact: lam (n_f,), contact radius, x and
    flank slope at the contact; the first-contact and tip x (the u = 0, 1 ends)."""
    lam = jnp.linspace(0.0, 1.0, n_f)
    r_p, r_g = contact_radii(pair, lam, options.path)
    r = r_p if which == "pinion" else r_g
    w = pair.wheel(which)
    s = jnp.sqrt(jnp.maximum(r**2 - w.r_base**2, 0.0))
    x, _, _, _ = involute_point(pair, which, s)
    prof = tooth_profile(pair, which)
    x_first = x[0] if which == "pinion" else x[-1]
    return {"lam": lam, "r": r, "x": x, "prof": prof, "x_first": x_first, "x_tip": prof.x_tip}


def _chord(geo, xs, xe):
    prof = geo["prof"]
    ys, ye = jnp.interp(xs, prof.x, prof.y), jnp.interp(xe, prof.x, prof.y)
    return jnp.sqrt((xe - xs) ** 2 + (ye - ys) ** 2)


def _lam_at(geo, which, x_thr):
    """lam where the contact point is at height x_thr (x(lam) monotone: increasing on the
    pinion, decreasing on the gear)."""
    lam, x = geo["lam"], geo["x"]
    if which == "pinion":
        return jnp.interp(x_thr, x, lam)
    return jnp.interp(x_thr, x[::-1], lam[::-1])


def _cell_fraction(lam, lo, hi):
    """Fraction of each profile cell [lam_i - h/2, lam_i + h/2] inside [lo, hi]
    (continuous in lo, hi: the smooth lost-contact mask)."""
    h = lam[1] - lam[0]
    a = jnp.maximum(lam - 0.5 * h, jnp.minimum(lo, hi))
    b = jnp.minimum(lam + 0.5 * h, jnp.maximum(lo, hi))
    return jnp.clip((b - a) / h, 0.0, 1.0)


def _above_fraction(geo, which, x_thr):
    """Cell fraction of the contact path where the contact point is above x_thr."""
    lt = _lam_at(geo, which, x_thr)
    lam = geo["lam"]
    if which == "pinion":        # x grows with lam
        return _cell_fraction(lam, lt, 2.0)
    return _cell_fraction(lam, -1.0, lt)


def _normal_gap_line(phi, s, d_y):
    """Distance [m] from a flank point along the flank's inward normal to a straight cut
    that lies d_y below it (tooth frame: flank at angle phi to the tooth axis, the cut's
    slope angle s): d_y cos s / cos(phi + s) (d_y cos phi when the cut is parallel to the
    flank; the group's destruction displacement, `faultDisplacement`)."""
    return d_y * jnp.cos(s) / jnp.cos(phi + s)


def _normal_gap_circle(x, y, phi, xm, ym, R, d_y):
    """Distance [m] from flank points (x, y) along the flank's inward normal (-sin phi,
    -cos phi) to the circle (centre xm, ym, radius R) of a face fault, where the cut lies
    d_y > 0 below the flank (0 elsewhere): the root of |P + d n - C| = R beyond P."""
    dx, dy = x - xm, y - ym
    dn = -jnp.sin(phi) * dx - jnp.cos(phi) * dy
    disc = jnp.maximum(dn**2 + R**2 - (dx**2 + dy**2), 1e-30)      # > 0: finite gradient where unused
    return jnp.where(d_y > 0.0, jnp.maximum(-dn + jnp.sqrt(disc), 0.0), 0.0)


def _bulge(prof, x1, x2, n: int = 257):
    """Largest distance [m] of a tooth outline (prof: x, y) from its chord between the
    heights x1 and x2."""
    xs = x1 + (x2 - x1) * jnp.linspace(0.0, 1.0, n)
    ys = jnp.interp(xs, prof.x, prof.y)
    y1, y2 = ys[0], ys[-1]
    c = jnp.sqrt((x2 - x1) ** 2 + (y2 - y1) ** 2)
    return jnp.max(jnp.abs((x2 - x1) * (ys - y1) - (y2 - y1) * (xs - x1))) / c


def _cut_edges(pair: GearPair, which: str, start: float, end: float, options: GMSOptions, n_f: int) -> dict:
    """A cut between the profile positions start and end of a tooth of `which`: the fine
    profile grid (`_wheel_geometry`), the edges' and middle's heights x (3,) [m], their
    path positions lam (3,), the mate's radii r_mate (3,) [m] that meet them, and the
    mate's roll L(r) = sqrt(r^2 - r_b^2) / r_b (the group's through-face convention)."""
    other = "gear" if which == "pinion" else "pinion"
    geo = _wheel_geometry(pair, which, options, n_f)
    span = geo["x_tip"] - geo["x_first"]
    xs, xe = geo["x_first"] + start * span, geo["x_first"] + end * span
    x3 = jnp.stack([xs, 0.5 * (xs + xe), xe])
    lam3 = jnp.stack([_lam_at(geo, which, v) for v in x3])
    rp3, rg3 = contact_radii(pair, lam3, options.path)
    rb = pair.wheel(other).r_base

    def roll(r):
        return jnp.sqrt(jnp.maximum(r**2 - rb**2, 0.0)) / rb
    return {"geo": geo, "other": other, "x": x3, "lam": lam3, "r_mate": rg3 if which == "pinion" else rp3,
            "roll": roll, "span": (jnp.minimum(lam3[0], lam3[2]), jnp.maximum(lam3[0], lam3[2]))}


def _crossings(cfg: GearPairConfig, pair: GearPair, f, tau, P: int, span):
    """The faulted tooth's crossings of a cut over the fault period P: for each pair q that
    holds the tooth (q = tooth mod its wheel's teeth), rho(tau) = (lam - lam_a) / (lam_b -
    lam_a), the crossing's fraction at mesh phases tau (in (0, 1) while it crosses)."""
    la, lb = span
    z = cfg.teeth_pinion if f.wheel == "pinion" else cfg.teeth_gear
    return [(jnp.mod(tau - q, P) / pair.eps_alpha - la) / (lb - la) for q in range(f.tooth, P, z)]


def through_bgu_displacement(pair: GearPair, f, options: GMSOptions, n_f: int = 2049):
    """The group's through-face displacement (`FaceFault(contact="bgu")`; its spur model's
    `calcFaultDispMeshForceT`, read from its code): (h [m], lam_a, lam_b). While the
    faulted pair's path position lam crosses [lam_a, lam_b] (its contact point between the
    cut's edges), the mesh sees the displacement -h (1 - cos 2 pi rho) / 2, rho = (lam -
    lam_a) / (lam_b - lam_a), times the whole mesh stiffness. h is the healthy flank's
    largest distance from the chord between the cut's edges, plus the same on the other
    wheel's flank between the points that meet those edges (independent of the cut's
    depth)."""
    cut = _cut_edges(pair, f.wheel, f.start, f.end, options, n_f)
    other, (xs, _, xe) = cut["other"], cut["x"]
    r_o = cut["r_mate"][::2]
    x_o, _, _, _ = involute_point(pair, other, jnp.sqrt(jnp.maximum(r_o**2 - pair.wheel(other).r_base**2, 0.0)))
    h = _bulge(cut["geo"]["prof"], xs, xe) + _bulge(tooth_profile(pair, other), x_o[0], x_o[1])
    return (h, *cut["span"])


def _through_bgu_compliance(pair, which, options, cut, thickness, centroid):
    """The group's through-face stiffness (`FaceFault(contact="bgu")`, read from its spur
    model's code): the faulted tooth's compliance per unit width on the profile grid, with
    the mate's change added (the two are in series). While the contact crosses the cut
    (tooth heights xs..xe, middle xm), the contact stays at the nearer edge (xs below xm,
    xe above) and the force turns: the load angle gains d_alpha = L(r_edge) - L(r), L(r) =
    sqrt(r^2 - r_b^2) / r_b on the mate, r running linearly in height from the mate's
    radius at that edge to its radius at xm (so it jumps at xm). Every term (Eqs. 8-11)
    takes the turned angle; the faulted tooth's section is the recessed one, bent about
    its shifted centroid."""
    geo, other, roll, m3, l_edge = cut["geo"], cut["other"], cut["roll"], cut["r_mate"], cut["lam"]
    xs, xm, xe = cut["x"]
    lam, x_c = geo["lam"], geo["x"]
    rpa, rga = contact_radii(pair, lam, options.path)
    m_all = rga if which == "pinion" else rpa
    low = (x_c >= xs) & (x_c <= xm)
    high = (x_c > xm) & (x_c <= xe)
    r_lo = m3[0] + (m3[1] - m3[0]) * (x_c - xs) / (xm - xs)
    r_hi = m3[1] + (m3[2] - m3[1]) * (x_c - xm) / (xe - xm)
    d_alpha = jnp.where(low, roll(m3[0]) - roll(r_lo), jnp.where(high, roll(m3[2]) - roll(r_hi), 0.0))
    r_self = jnp.where(low, jnp.interp(l_edge[0], lam, geo["r"]),
                       jnp.where(high, jnp.interp(l_edge[2], lam, geo["r"]), geo["r"]))
    r_mate = jnp.where(low, m3[0], jnp.where(high, m3[2], m_all))
    c_self = _compliance(pair, which, r_self, options, thickness=thickness, angle=d_alpha, centroid=centroid)
    return c_self + _compliance(pair, other, r_mate, options, angle=d_alpha) - _compliance(pair, other, m_all, options)


def _strip_overlap(z_lo, z_hi, a, b):
    """Fraction of each strip [z_lo, z_hi] inside [a, b] (continuous in a, b)."""
    return jnp.clip((jnp.minimum(z_hi, b) - jnp.maximum(z_lo, a)) / (z_hi - z_lo), 0.0, 1.0)


class FaultTables(eqx.Module):
    """A faulted tooth's strips on the fine profile grid lam (n_f,): for each of the
    n_s axial strips (centres z [m], width dz [m]) two parts, intact and recessed
    (index 0, 1): weight w (2, n_s, n_f) (the part's share of the strip times the
    fraction in contact), compliance per unit width c (2, n_s, n_f) [m/N * m] of this
    wheel's tooth (Eqs. 8-11 on the part's section), and deviation e (2, n_s, n_f) [m]
    (kept-contact recess, negative)."""

    w: jnp.ndarray
    c: jnp.ndarray
    e: jnp.ndarray
    z: jnp.ndarray
    dz: jnp.ndarray


def _compliance(pair, which, r, options, thickness=None, split=None, width=None, angle=None, centroid=None):
    cp = slice_compliances(pair, which, r, options.load_angle, thickness=thickness, split=split, width=width,
                           angle=angle, centroid=centroid)
    return sum(cp.values())


def _beam_width_compliance(pair, which, options, geo, z_cut_at):
    """The group's wide-beam breakage (`ToothBreakage(model="beam")`): what the contact
    width W_x(x_c) = W - z_cut(x_c) adds to this wheel's compliance per unit face width.
    Hertz (Eq. 7) and the fillet foundations (Eq. 11) of both wheels scale with W / W_x(x_c)
    (the group's model uses the reduced width in all three); all of it is carried by the
    faulted wheel's table, the pair's compliances being in series."""
    other = "gear" if which == "pinion" else "pinion"
    r_p, r_g = contact_radii(pair, geo["lam"], options.path)
    r_self, r_other = (r_p, r_g) if which == "pinion" else (r_g, r_p)
    c_h = 1.0 / hertz_stiffness_per_width(pair)
    f_self = slice_compliances(pair, which, r_self, options.load_angle)["fillet"]
    f_other = slice_compliances(pair, other, r_other, options.load_angle)["fillet"]
    w_c = 1.0 - z_cut_at(geo["x"]) / pair.width
    return (c_h + f_self + f_other) * (1.0 / w_c - 1.0)


def fault_tables(pair: GearPair, faults: Sequence, which: str, options: GMSOptions, n_f: int = 1025,
                 n_strips: int = 60) -> FaultTables:
    """The strips of one faulted tooth of wheel `which` (all `faults` on that tooth).

    Traceable in the fault sizes (the configs' floats may be replaced by tracers through
    `jax.tree_util`-free closures: see `faulty_gms_at(..., sizes=...)`)."""
    geo = _wheel_geometry(pair, which, options, n_f)
    prof, x_c, r_c = geo["prof"], geo["x"], geo["r"]
    W = pair.width
    edges = jnp.linspace(0.0, 1.0, n_strips + 1) * W
    z_lo, z_hi = edges[:-1], edges[1:]
    z_mid = 0.5 * (z_lo + z_hi)
    lost = jnp.zeros((n_strips, n_f))          # fraction of each strip/cell out of contact (intact part)
    rec_frac = jnp.zeros((n_strips, 1))         # share of each strip under the recess
    rec_lost = jnp.zeros((1, n_f))              # recess: fraction of cells out of contact
    rec_dev = jnp.zeros((1, n_f))
    y_front = None
    crack = None
    beam_cut = None
    bgu_edges = None
    x_first, x_tip = geo["x_first"], geo["x_tip"]
    span = x_tip - x_first
    for f in faults:
        if f.kind == "missing":
            lost = jnp.ones_like(lost)
        elif f.kind == "breakage":
            h, e = f.height_mm * 1e-3, f.extent_mm * 1e-3

            def z_cut_at(x, h=h, e=e):
                """Width cut off at tooth height x [m] (0 below the chip edge x_tip - h)."""
                return jnp.clip(e * (x - (x_tip - h)) / h, 0.0, e)
            if f.model == "beam":
                beam_cut = z_cut_at
            else:
                # slices z < z_cut(x_c) are truncated below the contact point
                cut = jnp.clip((z_cut_at(x_c)[None, :] - z_lo[:, None]) / (z_hi - z_lo)[:, None], 0.0, 1.0)
                lost = 1.0 - (1.0 - lost) * (1.0 - cut)
            if not (isinstance(f.tip_loss_mm, (int, float)) and f.tip_loss_mm == 0):
                tip = _above_fraction(geo, which, x_tip - f.tip_loss_mm * 1e-3)
                lost = 1.0 - (1.0 - lost) * (1.0 - tip[None, :])
        elif f.kind in ("spall", "destruction"):
            xs = x_first + f.start * span
            xe = x_first + f.end * span
            ys, ye = jnp.interp(xs, prof.x, prof.y), jnp.interp(xe, prof.x, prof.y)
            if f.kind == "spall":
                c = jnp.sqrt((xe - xs) ** 2 + (ye - ys) ** 2)
                d = f.depth_coef if f.depth_coef is not None else 2.0 * f.depth_um * 1e-6 / c
                R = c * (d + 1.0 / d) / 4.0
                nx, ny = jnp.abs(ys - ye) / c, (xe - xs) / c          # outward normal of the chord
                b = jnp.sqrt(jnp.maximum(R**2 - c**2 / 4.0, 0.0))
                xm, ym = 0.5 * (xs + xe) + b * nx, 0.5 * (ys + ye) + b * ny

                def cut_y(x, xm=xm, ym=ym, R=R, xs=xs, xe=xe):
                    arc = ym - jnp.sqrt(jnp.maximum(R**2 - (x - xm) ** 2, 1e-30))   # > 0: finite gradient outside the arc
                    return jnp.where((x > xs) & (x < xe), arc, jnp.inf)
            else:
                def cut_y(x, xs=xs, xe=xe, ys=ys, ye=ye):
                    line = ys + (ye - ys) * (x - xs) / (xe - xs)
                    return jnp.where((x > xs) & (x < xe), line, jnp.inf)

            def y_front(x, y, cut_y=cut_y):
                """The loaded flank's half-thickness at x [m], y the healthy one there."""
                return jnp.minimum(y, cut_y(x))

            rec_frac = (jnp.ones((n_strips, 1)) if f.band_mm is None else
                        _strip_overlap(z_lo, z_hi, f.band_mm[0] * 1e-3, f.band_mm[1] * 1e-3)[:, None])
            # recess depth at the contact along the flank's inward normal (the line of action)
            y_h = jnp.interp(x_c, prof.x, prof.y)
            d_y = jnp.maximum(y_h - y_front(x_c, y_h), 0.0)
            phi = jnp.arctan(-jnp.gradient(y_h, x_c))        # the flank's angle to the tooth axis
            if f.kind == "spall":
                d_n = _normal_gap_circle(x_c, y_h, phi, xm, ym, R, d_y)
            else:
                d_n = _normal_gap_line(phi, jnp.arctan((ye - ys) / (xe - xs)), d_y)
            if f.contact == "lost":
                lo, hi = _lam_at(geo, which, xs), _lam_at(geo, which, xe)
                rec_lost = _cell_fraction(geo["lam"], lo, hi)[None, :]
            elif f.contact == "kept":
                rec_dev = -d_n[None, :]
            else:                                # "bgu": its displacement is whole-mesh (faulty_gms_at)
                bgu_edges = (f.start, f.end)
        elif f.kind == "crack":
            q0 = f.depth_mm * 1e-3
            q1 = q0 if f.depth_end_mm is None else f.depth_end_mm * 1e-3
            crack = (q0 + (q1 - q0) * z_mid / W, jnp.deg2rad(f.angle_deg))
    # --- sections: intact (maybe cracked) and recessed (maybe cracked), per strip
    x_b = prof.x_base
    h_c = jnp.interp(x_b, prof.x, prof.y)

    width = None if beam_cut is None else (lambda x: 1.0 - beam_cut(x) / W)

    def comp_for(q, v, recessed):
        yf = y_front if (recessed and y_front is not None) else (lambda x, y: y)
        if q is None:
            if not recessed or y_front is None:
                return _compliance(pair, which, r_c, options, width=width)
            return _compliance(pair, which, r_c, options, thickness=lambda x, y: y + yf(x, y), width=width)
        h_q = h_c - q * jnp.sin(v)
        g_c = x_b + q * jnp.cos(v)

        def thick(x, y):
            # cracked between the crack's start (the base circle) and its tip's height only:
            # below x_b (the fillet) the loaded side is intact, so depth -> 0 is the healthy tooth
            front = jnp.where((x >= x_b) & (x <= g_c), jnp.minimum(yf(x, y), h_q), yf(x, y))
            return y + front
        return _compliance(pair, which, r_c, options, thickness=thick, split=g_c, width=width)

    if crack is None:
        c0 = jnp.broadcast_to(comp_for(None, None, False), (n_strips, n_f))
        c1 = jnp.broadcast_to(comp_for(None, None, True), (n_strips, n_f))
    else:
        qs, v = crack
        c0 = jax.vmap(lambda q: comp_for(q, v, False))(qs)
        c1 = jax.vmap(lambda q: comp_for(q, v, True))(qs) if y_front is not None else c0
    if bgu_edges is not None:
        def thick(x, y):
            return y + y_front(x, y)

        def centroid(x, y):
            return 0.5 * (y_front(x, y) - y)
        cut = _cut_edges(pair, which, bgu_edges[0], bgu_edges[1], options, n_f)
        c1 = jnp.broadcast_to(_through_bgu_compliance(pair, which, options, cut, thick, centroid), (n_strips, n_f))
    if beam_cut is not None:
        extra = _beam_width_compliance(pair, which, options, geo, beam_cut)
        c0, c1 = c0 + extra, c1 + extra
    keep = 1.0 - lost
    w0 = (1.0 - rec_frac) * keep
    w1 = rec_frac * keep * (1.0 - rec_lost)
    w = jnp.stack([w0, w1])
    c = jnp.stack([c0, c1])
    e = jnp.stack([jnp.zeros((n_strips, n_f)), jnp.broadcast_to(rec_dev, (n_strips, n_f))])
    return FaultTables(w=w, c=c, e=e, z=z_mid, dz=z_hi - z_lo)


# ---------------------------------------------------------------------------- pair stiffness
def _interp_rows(lam_q, lam, table):
    """table (..., n_f) sampled on lam, at lam_q (P, ...) broadcasting over the strips."""
    return jnp.interp(lam_q, lam, table)


def _pair_strips(pair, options, lam_grid, c_h, tp: Optional[FaultTables], tg: Optional[FaultTables],
                 lam_s):
    """Per-strip stiffness [N/m per m] and stiffness x deviation of a pair whose strips
    sit at lam_s (..., n_s): faulted (weights, sections) and the healthy reference."""
    kh = 1.0 / hertz_stiffness_per_width(pair)
    inside = (lam_s >= 0.0) & (lam_s <= 1.0)
    lc = jnp.clip(lam_s, 0.0, 1.0)
    cph = jnp.interp(lc, lam_grid, c_h["pinion"])
    cgh = jnp.interp(lc, lam_grid, c_h["gear"])
    k_healthy = jnp.where(inside, 1.0 / (kh + cph + cgh), 0.0)

    def parts(t, name):
        if t is None:
            return [(1.0, c_h[name] if name == "pinion" else c_h["gear"], 0.0)], True

        def at(tab):   # tab (n_s, n_f) -> (..., n_s)
            return jax.vmap(lambda row, l: jnp.interp(l, lam_grid, row), in_axes=(0, -1), out_axes=-1)(tab, lc)
        return [(at(t.w[i]), at(t.c[i]), at(t.e[i])) for i in range(2)], False

    pp, p_healthy = parts(tp, "pinion")
    gp, g_healthy = parts(tg, "gear")
    k = 0.0
    ke = 0.0
    for wp, cp_, ep in pp:
        for wg, cg_, eg in gp:
            cpv = cph if p_healthy else cp_
            cgv = cgh if g_healthy else cg_
            kk = wp * wg / (kh + cpv + cgv)
            k = k + kk
            ke = ke + kk * (ep + eg)
    k = jnp.where(inside, k, 0.0)
    ke = jnp.where(inside, ke, 0.0)
    return k, ke, k_healthy


class FaultyGMS(eqx.Module):
    """Faulty GMS over n_periods mesh cycles: tau (N,) [mesh cycles], gms (N,) [N/m],
    healthy (N,) the same without faults, force (N,) the faults' displacement force
    sum_n k_n e_n [N] (kept-contact recesses; 0 otherwise), n_per_mesh points per mesh."""

    tau: jnp.ndarray
    gms: jnp.ndarray
    healthy: jnp.ndarray
    force: jnp.ndarray
    n_periods: int = eqx.field(static=True)
    n_per_mesh: int = eqx.field(static=True)
    m1: Optional[jnp.ndarray] = None     # (N,) load moments E_k[u], E_k[u^2] (faulty_gms(..., moments=True))
    m2: Optional[jnp.ndarray] = None
    angle: Optional[jnp.ndarray] = None  # (N,) turn of the line of action [rad] (contact="bgu"; None: none)


def _check_sizes(n_per_mesh, n_f, n_strips):
    _checks.integer("n_per_mesh", n_per_mesh, 8, 1_000_000)
    _checks.integer("n_fine", n_f, 65, 100_001)
    _checks.integer("n_strips", n_strips, 1, 10_000)


def faulty_gms_at(cfg: GearPairConfig, faults, tau, options: GMSOptions = GMSOptions(), n_fine: int = 2049,
                  n_strips: int = 60, pair: Optional[GearPair] = None, validate: bool = True,
                  moments: bool = False):
    """(gms, healthy, force) at mesh phases tau [mesh cycles since pair 0 engaged] (any
    array; periodic with `fault_period`). Faults are validated against cfg first.

    pair: an optional runtime pair (traced) replacing cfg.to_runtime(). validate=False
    skips `check_faults` (for faults whose sizes are tracers, `with_sizes`: validate the
    nominal faults first). moments=True: (gms, healthy, force, m1, m2), with the faulty
    mesh's axial load moments (`gearjax.mesh.stiffness.load_moments`: the healthy pairs'
    plus each faulted pair's change over its strips, u = z - W/2)."""
    faults = check_faults(cfg, faults) if validate else tuple(faults)
    options.check_against(cfg)
    _check_sizes(16, n_fine, n_strips)
    pair = cfg.to_runtime() if pair is None else pair
    P = fault_period(cfg, faults)
    tau = jnp.asarray(tau, jnp.float64)
    dg = cfg._derived_float()                      # host floats (this may run under jit)
    n_pairs = default_n_pairs(dg["eps_alpha"] + dg["eps_beta"]) + 1
    n_slices = n_slices_for(cfg, options)
    table = stiffness_table(pair, options)
    healthy = mesh_stiffness(pair, table, tau, options, n_pairs, n_slices)
    W = pair.width
    if moments:
        m1h, m2h = load_moments(pair, table, tau, options, n_pairs, n_slices)
        K1, K2 = m1h * healthy, m2h * healthy
    if not faults:
        out = (healthy, healthy, jnp.zeros_like(healthy))
        return out + (m1h, m2h) if moments else out
    lam_grid, c_h = _healthy_compliances(pair, options, n_fine)
    tabs = {k: fault_tables(pair, v, k[0], options, n_fine, n_strips) for k, v in _by_tooth(faults).items()}
    zp, zg = cfg.teeth_pinion, cfg.teeth_gear
    r = pair.eps_beta / pair.eps_alpha
    spur = dg["eps_beta"] / dg["eps_alpha"] < 1e-12
    gms = healthy
    force = jnp.zeros_like(healthy)
    bgu_window = jnp.zeros_like(healthy)       # the "bgu" through faults' -h (1 - cos) / 2, on the whole mesh
    for f in faults:
        if isinstance(f, FaceFault) and f.contact == "bgu":
            h_b, la, lb = through_bgu_displacement(pair, f, options, n_fine)
            for rho in _crossings(cfg, pair, f, tau, P, (la, lb)):
                inside = (rho > 0.0) & (rho < 1.0)
                bgu_window = bgu_window - jnp.where(inside, h_b * 0.5 * (1.0 - jnp.cos(2.0 * jnp.pi * rho)), 0.0)
    for q in range(P):
        tp = tabs.get(("pinion", q % zp))
        tg = tabs.get(("gear", q % zg))
        if tp is None and tg is None:
            continue
        lam_lead = jnp.mod(tau - q, P) / pair.eps_alpha
        strips = (tp or tg)
        if options.mode == "paper" and not spur:
            ws = options.slice_width_um * 1e-6
            lam_n, k_n = paper_slices(pair, table, lam_lead, options, n_slices)
            active = k_n > 0
            # each paper slice uses the strip containing its centre
            z_n = (jnp.arange(n_slices) + 0.5) * ws
            idx = jnp.clip(jnp.floor(z_n / W * n_strips).astype(jnp.int32), 0, n_strips - 1)
            k, ke, kh_ = _pair_strips(pair, options, lam_grid, c_h, _rows(tp, idx), _rows(tg, idx), lam_n)
            kf_sum = jnp.sum(jnp.where(active, ws * k, 0.0), -1)
            kh_sum = jnp.sum(jnp.where(active, ws * kh_, 0.0), -1)
            ke_sum = jnp.sum(jnp.where(active, ws * ke, 0.0), -1)
            u, u2 = z_n - 0.5 * W, (z_n - 0.5 * W) ** 2 + ws**2 / 12.0
            dk = jnp.where(active, ws * (k - kh_), 0.0)
        else:
            lam_s = lam_lead[..., None] - r * strips.z / W
            k, ke, kh_ = _pair_strips(pair, options, lam_grid, c_h, tp, tg, lam_s)
            if options.mode == "paper":        # spur, paper mode: the loaded width floor(W/ws) ws
                scale = options.method.spur_width(pair) / W
            else:
                scale = 1.0
            kf_sum = scale * jnp.sum(strips.dz * k, -1)
            kh_sum = scale * jnp.sum(strips.dz * kh_, -1)
            ke_sum = scale * jnp.sum(strips.dz * ke, -1)
            u, u2 = strips.z - 0.5 * W, (strips.z - 0.5 * W) ** 2 + strips.dz**2 / 12.0
            dk = scale * strips.dz * (k - kh_)
        # the pair's change, relative to its healthy strips on the fine grid, applied to its
        # value in the healthy GMS (so a lost pair cancels exactly, whatever the grids)
        k_tab = single_pair_stiffness(pair, table, lam_lead, options, n_slices)
        pos = kh_sum > 1e-9 * jnp.max(kh_sum)
        ratio = jnp.where(pos, k_tab / jnp.where(pos, kh_sum, 1.0), 1.0)
        gms = gms + jnp.where(pos, ratio * kf_sum - k_tab, kf_sum - kh_sum)
        force = force + ratio * ke_sum
        if moments:
            K1 = K1 + ratio * jnp.sum(dk * u, -1)
            K2 = K2 + ratio * jnp.sum(dk * u2, -1)
    force = force + bgu_window * gms
    if not moments:
        return gms, healthy, force
    pos = gms > 1e-9 * jnp.max(healthy)
    safe = jnp.where(pos, gms, 1.0)
    return (gms, healthy, force, jnp.where(pos, K1 / safe, 0.0), jnp.where(pos, K2 / safe, W**2 / 12.0))


def _healthy_compliances(pair, options, n_fine):
    """The fine profile grid lam (n_fine,) and each wheel's healthy tooth compliance per
    unit width on it (Eqs. 8-11) [m/N * m]."""
    lam_grid = jnp.linspace(0.0, 1.0, n_fine)
    r_p, r_g = contact_radii(pair, lam_grid, options.path)
    return lam_grid, {w: _compliance(pair, w, r_p if w == "pinion" else r_g, options) for w in WHEELS}


def _by_tooth(faults) -> dict:
    """{(wheel, tooth): [faults on that tooth]} in the order of first appearance."""
    teeth = {}
    for f in faults:
        teeth.setdefault((f.wheel, f.tooth), []).append(f)
    return teeth


class FaultSliceMap(eqx.Module):
    """The faulted slices of one faulted tooth while its pair passes the mesh (the mate
    healthy): mesh_periods (n_lead,) since the pair engaged, z_mm (n_s,) strip centres
    from the face end that enters contact first, ratio (n_lead, n_s) faulty / healthy
    strip stiffness, deviation_um (n_lead, n_s) the fault's profile deviation at the
    contact [um] (kept-contact recesses, negative; 0 elsewhere). NaN where the strip is
    out of contact (both) or carries nothing (deviation)."""

    mesh_periods: jnp.ndarray
    z_mm: jnp.ndarray
    ratio: jnp.ndarray
    deviation_um: jnp.ndarray
    wheel: str = eqx.field(static=True)
    tooth: int = eqx.field(static=True)
    label: str = eqx.field(static=True)


def fault_slice_maps(cfg: GearPairConfig, faults, options: GMSOptions = GMSOptions(), n_lead: int = 200,
                     n_strips: int = 60, n_fine: int = 1025) -> tuple:
    """One `FaultSliceMap` per faulted tooth (the slices each fault changes, for the
    figures of `gearjax errors --fault` and `gearjax gms --fault`). Strip k sits at
    lam = lam_lead - r z_k / W (r = eps_beta / eps_alpha), as in `faulty_gms_at`."""
    faults = check_faults(cfg, faults)
    options.check_against(cfg)
    _checks.integer("n_lead", n_lead, 2, 1_000_000)
    _check_sizes(16, n_fine, n_strips)
    pair = cfg.to_runtime()
    return tuple(_slice_map(pair, tuple(fs), wheel, tooth, options, n_lead, n_strips, n_fine)
                 for (wheel, tooth), fs in _by_tooth(faults).items())


@functools.partial(jax.jit, static_argnums=(1, 2, 3, 4, 5, 6, 7))
def _slice_map(pair, fs, wheel, tooth, options, n_lead, n_strips, n_fine):
    lam_grid, c_h = _healthy_compliances(pair, options, n_fine)
    r = pair.eps_beta / pair.eps_alpha
    lam_lead = jnp.linspace(0.0, 1.0, n_lead) * (1.0 + r)
    tab = fault_tables(pair, fs, wheel, options, n_fine, n_strips)
    lam_s = lam_lead[:, None] - r * tab.z / pair.width
    k, ke, kh = _pair_strips(pair, options, lam_grid, c_h, tab if wheel == "pinion" else None,
                             tab if wheel == "gear" else None, lam_s)
    inside = (lam_s >= 0.0) & (lam_s <= 1.0)
    ratio = jnp.where(inside & (kh > 0), k / jnp.where(kh > 0, kh, 1.0), jnp.nan)
    carries = inside & (k > 1e-9 * jnp.max(kh))
    dev = jnp.where(carries, ke / jnp.where(carries, k, 1.0) * 1e6, jnp.nan)
    return FaultSliceMap(mesh_periods=lam_lead * pair.eps_alpha, z_mm=tab.z * 1e3, ratio=ratio,
                         deviation_um=dev, wheel=wheel, tooth=tooth,
                         label="; ".join(fault_spec(f) for f in fs))


def _rows(t: Optional[FaultTables], idx):
    if t is None:
        return None
    return FaultTables(w=t.w[:, idx], c=t.c[:, idx], e=t.e[:, idx], z=t.z[idx], dz=t.dz[idx])


def healthy_cells(cfg: GearPairConfig, options: GMSOptions, n_per_mesh: int, n_periods: int):
    """The healthy table of a faulty one as the simulator's (`gms_cycle`: cell means in
    smooth mode by default), tiled over n_periods mesh periods, or None when the options
    sample points. A faulty table on cells is this plus the faults' change of the stiffness
    at the points (faulty - healthy from `faulty_gms_at`)."""
    if options.table_sampling != "cell":
        return None
    _, cells = gms_cycle(cfg.replace(crowning_um=0.0), options, n_per_mesh)
    return jnp.tile(cells, n_periods)


def faulty_gms(cfg: GearPairConfig, faults, options: GMSOptions = GMSOptions(), n_per_mesh: int = 512,
               n_fine: int = 2049, n_strips: int = 60, moments: bool = False) -> FaultyGMS:
    """The faulty GMS over its period (`fault_period` mesh cycles: the faulted tooth meets
    every tooth of the other wheel), n_per_mesh points per mesh cycle, with the healthy
    GMS and the faults' displacement force on the same grid."""
    faults = check_faults(cfg, faults)
    options.check_against(cfg)
    _check_sizes(n_per_mesh, n_fine, n_strips)
    P = fault_period(cfg, faults)
    if P * n_per_mesh > 20_000_000:
        raise ValueError(f"n_per_mesh = {n_per_mesh} is outside its valid range [8, {20_000_000 // P}] "
                         f"for a period of {P} mesh cycles")
    tau = jnp.arange(P * n_per_mesh, dtype=jnp.float64) / n_per_mesh
    res = _faulty_jit(cfg, faults, tau, options, n_fine, n_strips, moments)
    gms, healthy = res[0], res[1]
    cells = healthy_cells(cfg, options, n_per_mesh, P)
    if cells is not None:
        gms, healthy = gms - healthy + cells, cells
    m1, m2 = (res[3], res[4]) if moments else (None, None)
    angle = bgu_line_of_action(cfg, faults, tau, options, n_fine)
    return FaultyGMS(tau=tau, gms=gms, healthy=healthy, force=res[2], n_periods=P, n_per_mesh=n_per_mesh,
                     m1=m1, m2=m2, angle=angle)


def bgu_line_of_action(cfg: GearPairConfig, faults, tau, options: GMSOptions = GMSOptions(), n_fine: int = 2049):
    """The group's turning line of action over a through-face cut (`FaceFault(contact="bgu")`;
    its spur model's `calcAlphaCyc`, read from its code): the angle [rad] added to the
    pressure angle of the mesh stiffness's direction at mesh phases tau, or None when no
    fault uses that convention. While the faulted pair crosses the cut (rho from 0 to 1, as
    `through_bgu_displacement`), with R_s, R_m, R_e the mate's radii meeting the cut's start
    edge, middle height and end edge and L(r) = sqrt(r^2 - r_b^2) / r_b: L(R_s) - L(r) with r
    from R_s to R_m over rho < 1/2, then L(R_e) - L(r) with r from R_m to R_e (the
    reference's order in time). Its displacement force keeps the nominal direction."""
    bgu = [f for f in faults if isinstance(f, FaceFault) and f.contact == "bgu"]
    if not bgu:
        return None
    pair = cfg.to_runtime()
    P = fault_period(cfg, faults)
    tau = jnp.asarray(tau, jnp.float64)
    out = jnp.zeros_like(tau)
    for f in bgu:
        cut = _cut_edges(pair, f.wheel, f.start, f.end, options, n_fine)
        R_s, R_m, R_e = cut["r_mate"]
        roll = cut["roll"]
        for rho in _crossings(cfg, pair, f, tau, P, cut["span"]):
            first = roll(R_s) - roll(R_s + (R_m - R_s) * 2.0 * rho)
            second = roll(R_e) - roll(R_m + (R_e - R_m) * (2.0 * rho - 1.0))
            out = out + jnp.where((rho > 0.0) & (rho < 1.0), jnp.where(rho < 0.5, first, second), 0.0)
    return out


def _faulty_jit(cfg, faults, tau, options, n_fine, n_strips, moments=False):
    return _faulty_compiled(cfg, faults, options, n_fine, n_strips, moments)(tau)


_COMPILED = {}


def _faulty_compiled(cfg, faults, options, n_fine, n_strips, moments=False):
    key = (cfg, faults, options, n_fine, n_strips, moments)
    if key not in _COMPILED:
        if len(_COMPILED) > 16:
            _COMPILED.clear()
        _COMPILED[key] = jax.jit(lambda t: faulty_gms_at(cfg, faults, t, options, n_fine, n_strips, validate=False,
                                                         moments=moments))
    return _COMPILED[key]


class FaultForce(eqx.Module):
    """The faults' displacement force [N] tabulated over the fault period, looked up by
    the mesh phase (a `PeriodicForce`-like excitation for `OdeModel`), optionally summed
    with another excitation `other` (profile errors) looked up by the same phase."""

    values: jnp.ndarray
    n_per_mesh: int = eqx.field(static=True)
    other: Optional[object] = None
    lookup: str = eqx.field(static=True, default="mesh")

    def with_other(self, other) -> "FaultForce":
        """This force plus another excitation (looked up by that one's phase)."""
        if other is None:
            return self
        return FaultForce(values=self.values, n_per_mesh=self.n_per_mesh, other=other,
                          lookup=getattr(other, "lookup", "mesh"))

    def force(self, tau):
        from ..._interp import periodic_interp

        f = periodic_interp(self.values, tau * self.n_per_mesh)
        return f if self.other is None else f + self.other.force(tau)


def fault_force(fg: FaultyGMS, other=None, lookup: str = "mesh") -> Optional[FaultForce]:
    """The displacement force of a `FaultyGMS` as an excitation (None when it is zero and
    there is no other excitation). lookup: the phase it is looked up by, "mesh" (the
    mesh phase of the stiffness: the deviation moves with the tooth) or "nominal" (the
    nominal phase of the motor angle: the group's model's convention, the stage's
    `DeviationConventions.excitation_phase`); an `other` excitation must use the same."""
    _checks.choice("lookup", lookup, ("mesh", "nominal"))
    if other is not None and getattr(other, "lookup", "mesh") != lookup:
        raise ValueError(f"lookup = {lookup!r}: the other excitation is looked up by "
                         f"{getattr(other, 'lookup', 'mesh')!r}; give both the same phase")
    if other is None and not bool(jnp.any(fg.force != 0)):
        return None
    return FaultForce(values=fg.force, n_per_mesh=fg.n_per_mesh, other=other, lookup=lookup)
