"""The fault configs and their spec language: one frozen, validated dataclass per fault type
(`MissingTooth`, `ToothBreakage`, `FaceFault`, `ToothDestruction`, `RootCrack`; customary
units, checked in `__post_init__`, `check_against(cfg)` for the limits the geometry sets,
`severity()`), `FAULT_TYPES`, the compact spec `TYPE:key=value,...` (`parse_fault`,
`fault_spec`), labels, `with_sizes` for tracing, a list's validation against the geometry
(`check_faults`) and the faulty GMS's period (`fault_period`).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import numpy as np

from ... import _checks
from ..geometry import GearPairConfig
from ..profile import tooth_profile
from ..stiffness import GMSOptions
from ._cuts import _chord, _wheel_geometry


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


def _by_tooth(faults) -> dict:
    """{(wheel, tooth): [faults on that tooth]} in the order of first appearance."""
    teeth = {}
    for f in faults:
        teeth.setdefault((f.wheel, f.tooth), []).append(f)
    return teeth
