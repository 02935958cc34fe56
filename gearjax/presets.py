"""The one preset registry: name -> `Preset` (stages' geometry, `Conventions`, rig, doc).

Each preset owns a `gearjax.conventions.Conventions` (`Conventions.physical()` unless it
says otherwise) and builds its objects from it: `get_preset`, `gms_options_for`,
`deviation_conventions_for`, `profile_errors_for` and `get_train` lower it into the
geometry's, the GMS options', the deviation conventions', the profile-error spec's and the
rig's fields, and each takes `conventions=` (a `Conventions`, "physical" / "reference", or a
dict of single-field overrides) to replace the preset's.

Every command and API entry accepts every preset. A single-stage preset has one stage
(13 DOF); `phm09_helical` has two (25 DOF). Geometry-level entries (`info`, `gms`,
`errors`) act on one stage (`stage=0` by default); geometry overrides apply to it.

Presets:
- `khk` (default): the paper's KHK pair. The paper's Table 2 is missing from our copy;
  this is a RECONSTRUCTION: normal module 2 mm, 20:40 teeth, helix angle 21.5 deg, face
  width 20 mm, 20 deg normal pressure angle, steel. It gives the paper's stated total
  contact ratio of about 2.65 (Sec. 2.5). Rig of the group's public spur model.
- `bgu_spur_17_38`: the spur case of the group's public model (reference outputs in
  `tests/data/bgu-spur`, README there): m 3 mm, 17:38, W 15 mm, 20 deg, E 210 GPa,
  nu 0.3, rho 7840, bore radius 10 mm, parabolic tip relief 1 mm x 1 mm, its rig:
  bearings 1.9e8 N/m, tilting stiffness 1e8 N m/rad, shafts radius 10 mm, lengths 200 and
  600 mm, brake 4.5e-3 kg m^2, modal zeta 0.05; and the reference's conventions,
  `Conventions.reference()` (`gearjax.conventions`, docs/conventions.md): its tip relief
  and inertia formulas, GMS conventions (contact radius linear in time, constant pressure
  angle, point sampling), damping on absolute velocities, and profile-deviation
  conventions (rows uniform in radius, spline, the error force looked up by the nominal
  input angle; `deviation_conventions_for`).
- `ross_62_62`: m 2 mm, 62:62, W 20 mm, bore diameter 35 mm, E 206 GPa, nu 0.3,
  rho 7810, no relief (the ROSS rotordynamics library's gear pair).
- `phm09_helical`: two-stage helical train with the PHM09 gearbox's teeth (16:48, then
  24:40). ASSUMED (the data challenge does not publish them; overridable): normal module
  2 mm, helix angle 20 deg, face width 20 mm, 20 deg pressure angle, steel, bore radius
  10 mm, intermediate shaft 100 mm, the rig values of the group's model.
"""
from __future__ import annotations

import dataclasses
from typing import Optional

from .conventions import LOWERING, Conventions
from .mesh.deviations import DeviationConventions, ProfileErrorSpec
from .mesh.geometry import GearPairConfig
from .mesh.stiffness import GMSOptions, gms_method

__all__ = ["Preset", "PRESETS", "DEFAULT_PRESET", "preset", "get_preset", "get_train", "gms_options_for",
           "preset_names", "deviation_conventions_for", "profile_errors_for", "Conventions"]

DEFAULT_PRESET = "khk"


@dataclasses.dataclass(frozen=True)
class Preset:
    """A named train: geometry fields per stage, its `Conventions` (physical unless it says
    otherwise; lowered into the stages' geometry, GMS options and deviation conventions and
    the rig, `gearjax.conventions`), other GMS option and rig fields, a doc line."""

    name: str
    doc: str
    stages: tuple
    conventions: Conventions = Conventions.physical()
    gms: tuple = ()          # (field, value) pairs of GMSOptions beyond the conventions', shared by the stages
    rig: tuple = ()          # (field, value) pairs of RigConfig beyond the conventions'

    @property
    def n_stages(self) -> int:
        return len(self.stages)

    @property
    def deviations(self) -> tuple:
        """(field, value) pairs of mesh.deviations.DeviationConventions (the conventions')."""
        return tuple(self.conventions.deviation_fields().items())


# the geometry of each stage; the conventions' fields (tip_relief_convention, inertia_formula)
# come from the preset's Conventions
_BGU_SPUR = dict(module_mm=3.0, teeth_pinion=17, teeth_gear=38, face_width_mm=15.0,
                 pressure_angle_deg=20.0, helix_angle_deg=0.0, bore_radius_mm=10.0,
                 tip_relief=True, tip_relief_length_mm=1.0, tip_relief_depth_um=1000.0,
                 youngs_modulus_gpa=210.0, poisson_ratio=0.3, density_kg_m3=7840.0)
_ROSS = dict(module_mm=2.0, teeth_pinion=62, teeth_gear=62, face_width_mm=20.0,
             pressure_angle_deg=20.0, helix_angle_deg=0.0, bore_radius_mm=17.5,
             tip_relief=False, youngs_modulus_gpa=206.0, poisson_ratio=0.3, density_kg_m3=7810.0)
_KHK = dict(module_mm=2.0, teeth_pinion=20, teeth_gear=40, face_width_mm=20.0,
            pressure_angle_deg=20.0, helix_angle_deg=21.5, bore_radius_mm=10.0,
            tip_relief=False, youngs_modulus_gpa=210.0, poisson_ratio=0.3, density_kg_m3=7840.0)
_PHM1 = dict(module_mm=2.0, teeth_pinion=16, teeth_gear=48, face_width_mm=20.0,
             pressure_angle_deg=20.0, helix_angle_deg=20.0, bore_radius_mm=10.0)
_PHM2 = dict(module_mm=2.0, teeth_pinion=24, teeth_gear=40, face_width_mm=20.0,
             pressure_angle_deg=20.0, helix_angle_deg=20.0, bore_radius_mm=10.0)

PRESETS: dict[str, Preset] = {p.name: p for p in (
    Preset("khk", "the paper's KHK helical pair (reconstructed): m_n 2 mm, 20:40, helix 21.5 deg, W 20 mm",
           (tuple(_KHK.items()),)),
    # the group's model's conventions (docs/conventions.md): its tip relief and inertia
    # formulas, GMS path, load angle and point sampling, damping on absolute velocities,
    # deviation rows uniform in radius, spline, error force looked up by the nominal angle
    Preset("bgu_spur_17_38", "the group's public spur model: m 3 mm, 17:38, W 15 mm, tip relief, its conventions",
           (tuple(_BGU_SPUR.items()),), conventions=Conventions.reference()),
    Preset("ross_62_62", "the ROSS rotordynamics pair: m 2 mm, 62:62, W 20 mm, bore 35 mm",
           (tuple(_ROSS.items()),)),
    Preset("phm09_helical", "two-stage train with the PHM09 gearbox's teeth (16:48, 24:40), assumed dimensions",
           (tuple(_PHM1.items()), tuple(_PHM2.items()))),
)}


def _conventions(p: Preset, conventions) -> Conventions:
    """The preset's conventions, or the given ones (a Conventions, "physical" / "reference",
    or a dict of single-field overrides of the preset's)."""
    return Conventions.coerce(conventions, p.conventions)


def preset_names() -> tuple:
    return tuple(sorted(PRESETS))


def preset(name: str) -> Preset:
    """The registered preset (ValueError naming the valid ones otherwise)."""
    if not isinstance(name, str) or name not in PRESETS:
        raise ValueError(f"preset = {name!r} is unknown; valid presets: {', '.join(preset_names())}")
    return PRESETS[name]


def _stage_index(p: Preset, stage: int) -> int:
    if not (isinstance(stage, int) and 0 <= stage < p.n_stages):
        raise ValueError(f"stage = {stage!r} is outside its valid range [0, {p.n_stages - 1}] "
                         f"(preset {p.name} has {p.n_stages} stage(s))")
    return stage


def get_preset(name: str, stage: int = 0, conventions=None, **overrides) -> GearPairConfig:
    """Geometry config of one stage of the preset, with field overrides (None = keep);
    conventions: replaces the preset's (`get_train`)."""
    p = preset(name)
    kw = dict(p.stages[_stage_index(p, stage)])
    kw.update(_conventions(p, conventions).geometry_fields())
    kw.update({k: v for k, v in overrides.items() if v is not None})
    unknown = set(kw) - set(GearPairConfig.__dataclass_fields__)
    if unknown:
        raise ValueError(f"unknown geometry field(s): {', '.join(sorted(unknown))}")
    return GearPairConfig(**kw)


def gms_options_for(name: str, mode: Optional[str] = None, slice_width_um: Optional[float] = None,
                    conventions=None, **overrides) -> GMSOptions:
    """The preset's default `GMSOptions` (its conventions' path, load angle and sampling),
    with overrides (None = keep); mode ("smooth" or "paper") and slice_width_um [um] select
    the method (`SmoothGMS()` / `PaperGMS(...)`); conventions: replaces the preset's."""
    p = preset(name)
    kw = _conventions(p, conventions).gms_fields()
    kw.update(dict(p.gms))
    kw.update({k: v for k, v in overrides.items() if v is not None})
    if mode is not None or slice_width_um is not None:
        kw["method"] = gms_method("smooth" if mode is None else mode, slice_width_um)
    return GMSOptions(**kw)


def get_train(name: str, rig=None, stage: int = 0, gms: Optional[GMSOptions] = None, conventions=None,
              **geometry_overrides):
    """The preset's `TrainConfig`; geometry overrides apply to `stage` (default the first).

    conventions: a `Conventions`, "physical" / "reference", or a dict of single-field
    overrides (`{"damping_frame": "elastic"}`) that replaces the preset's (None: the
    preset's); lowered into the stages' geometry, GMS options and deviation conventions
    and the rig. A `rig` or `gms` given is used as it is. The train's `conventions` record
    what it was built with (its lowered fields read back; None when its stages' geometry
    conventions differ)."""
    from .dynamics.train import RigConfig, Stage, TrainConfig

    p = preset(name)
    _stage_index(p, stage)
    conv = _conventions(p, conventions)
    opts = gms_options_for(name, conventions=conv) if gms is None else gms
    deviations = DeviationConventions(**conv.deviation_fields())
    stages = tuple(Stage(get_preset(name, j, conventions=conv, **(geometry_overrides if j == stage else {})),
                         opts, deviations)
                   for j in range(p.n_stages))
    if rig is None:
        rig = RigConfig(**{**conv.rig_fields(), **dict(p.rig)})
    return TrainConfig(stages=stages, rig=rig, conventions=_recorded(conv, stages, rig))


def _recorded(conv: Conventions, stages: tuple, rig) -> Optional[Conventions]:
    """The conventions a train was built with, its lowered fields read back (explicit
    geometry overrides, gms or rig included; `LOWERING`); None when the stages' differ."""
    fields = {}
    for obj, of in (("geometry", lambda s: s.geometry), ("gms", lambda s: s.gms),
                    ("deviations", lambda s: s.deviations)):
        for attr, name in LOWERING[obj].items():
            values = {getattr(of(s), attr) for s in stages}
            if len(values) != 1:
                return None
            fields[name] = values.pop()
    fields.update({name: getattr(rig, attr) for attr, name in LOWERING["rig"].items()})
    return conv.replace(**fields)


def deviation_conventions_for(preset_name: str, conventions=None, **overrides) -> DeviationConventions:
    """The preset's `DeviationConventions` (its conventions' `deviation_fields()`), with
    overrides (None = keep); conventions: replaces the preset's. Physical unless the
    preset says otherwise."""
    kw = _conventions(preset(preset_name), conventions).deviation_fields()
    kw.update({k: v for k, v in overrides.items() if v is not None})
    unknown = set(kw) - {f.name for f in dataclasses.fields(DeviationConventions)}
    if unknown:
        raise ValueError(f"unknown deviation convention field(s): {', '.join(sorted(unknown))}")
    return DeviationConventions(**kw)


def profile_errors_for(preset_name: str, **kw) -> ProfileErrorSpec:
    """A `ProfileErrorSpec` (keywords: its fields) with the preset's conventions (its
    tolerance source and `deviation_conventions_for`): `profile_errors_for("bgu_spur_17_38",
    grade=7)` draws as the group's model. `conventions` may also be a `Conventions` (or
    "physical" / "reference", or a dict of single-field overrides), replacing the preset's."""
    given = kw.pop("conventions", None)
    if isinstance(given, DeviationConventions):
        conv, deviations = _conventions(preset(preset_name), None), given
    else:
        conv = _conventions(preset(preset_name), given)
        deviations = DeviationConventions(**conv.deviation_fields())
    fields = {**conv.profile_error_fields(), "conventions": deviations}
    fields.update(kw)
    return ProfileErrorSpec(**fields)
