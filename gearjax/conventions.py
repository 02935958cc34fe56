"""The modelling conventions of a train, in ONE object: `Conventions` (docs/conventions.md).

gearjax reproduces the group's public spur model (the reference: arXiv:2410.05073, its
outputs in `tests/data/bgu-spur/`, the `bgu_spur_17_38` preset) and is, by default,
physical. Where the two differ, the choice is a field of `Conventions`:
`Conventions.physical()` (every preset but one) and `Conventions.reference()` (the group's
model, `bgu_spur_17_38`). A preset owns a `Conventions`; `gearjax.presets` lowers it, as
torax lowers its config, to the fields of the objects that run (the geometry, the GMS
options, the rig, the deviation conventions, the profile-error spec, the fault specs),
which keep those fields as their runtime values:

    conventions.geometry_fields()     -> GearPairConfig(tip_relief_convention, inertia_formula)
    conventions.gms_fields()          -> GMSOptions(path, load_angle, sampling)
    conventions.rig_fields()          -> RigConfig(damping_frame)
    conventions.deviation_fields()    -> DeviationConventions(grid, interpolation, excitation_phase)
    conventions.profile_error_fields() -> ProfileErrorSpec(source)
    conventions.fault_fields(kind)    -> FaceFault(contact) of a through-face fault ("through"),
                                         ToothBreakage(model) ("breakage")

`gearjax.presets.get_train(name, conventions=...)` takes a `Conventions` or a dict of
single-field overrides (`{"damping_frame": "elastic"}`) that replaces the preset's.

This module is the bottom layer: it imports nothing of gearjax but `_checks`, so it names
its valid values itself (`tests/test_conventions.py` checks them against the objects').
"""
from __future__ import annotations

import dataclasses
from typing import Mapping, Optional, Union

from . import _checks

__all__ = ["Conventions", "CONVENTION_CHOICES", "LOWERING"]

#: the valid values of every field (None: the GMS method's own sampling)
CONVENTION_CHOICES = {
    "tip_relief_convention": ("removal", "bgu"),
    "inertia_formula": ("disc", "bgu"),
    "gms_path": ("line_of_action", "reference"),
    "load_angle": ("local", "pressure"),
    "gms_sampling": (None, "cell", "point"),
    "damping_frame": ("elastic", "absolute"),
    "deviation_grid": ("roll", "radius"),
    "deviation_interpolation": ("linear", "spline"),
    "excitation_phase": ("mesh", "nominal"),
    "tolerance_source": ("bgu", "iso1328-2013", "iso1328-1995"),
    "through_face_contact": ("lost", "kept", "bgu"),
    "breakage_model": ("slices", "beam"),
}

#: per object the conventions lower to: its field -> the `Conventions` field it comes from
#: (the fault fields lower per fault kind: `Conventions.fault_fields`)
LOWERING = {
    "geometry": {"tip_relief_convention": "tip_relief_convention", "inertia_formula": "inertia_formula"},
    "gms": {"path": "gms_path", "load_angle": "load_angle", "sampling": "gms_sampling"},
    "rig": {"damping_frame": "damping_frame"},
    "deviations": {"grid": "deviation_grid", "interpolation": "deviation_interpolation",
                   "excitation_phase": "excitation_phase"},
    "profile_errors": {"source": "tolerance_source"},
}


@dataclasses.dataclass(frozen=True)
class Conventions:
    """Every switch between the group's spur model (the reference) and the physical model.

    Each field names its values as the object it lowers to does (a value "bgu" names the
    group's formula). Sources: ../shared/notes/model-notes.md (sections 3, 5, 6),
    tests/data/bgu-spur/README.md, docs/excitation.md, docs/faults.md, README.md
    ("Physical defaults vs the group's model"); the table in docs/conventions.md.

    Geometry (`GearPairConfig`):

    tip_relief_convention: what `tip_relief_depth_um` measures. "removal" (physical): the
        half-thickness removed at the tip by the parabolic relief. "bgu" (reference): the
        group's model's parabola, whose depth is the drop from the relief edge to the tip
        (1 mm x 1 mm removes about 0.45 mm at a module-3 tip; model notes section 5).
    inertia_formula: the wheels' diametral (tilting) inertia. "disc" (physical): a solid
        disc, m (3 R^2 + W^2) / 12 (polar m R^2 / 2). "bgu" (reference): the group's model
        writes m (3 R^2 + W^2) without the division by 12 (tilt inertias 12 times a disc's).

    GMS (`GMSOptions`):

    gms_path (`GMSOptions.path`): how the contact position maps to the contact radii.
        "line_of_action" (physical): the contact moves uniformly along the line of action.
        "reference": the group's model spreads its profile points, sampled uniformly in
        radius, linearly in time over the contact duration (model notes section 5); the
        physical path raises the spur GMS mean by 9.7 % (tests/test_stiffness.py).
    load_angle: "local" (physical): the force along the line of action, at the load angle
        of the contact point. "pressure" (reference): the force's components at the
        constant pressure angle (F_s = cos a, F_a = sin a; model notes section 5).
    gms_sampling (`GMSOptions.sampling`): how the simulator's GMS table over a mesh cycle
        samples the GMS. None (physical): the method's own, "cell" (exact cell means,
        smooth in the geometry) in smooth mode, "point" in paper mode. "point" (reference):
        the GMS at the phase, as the group's model samples it. "cell": cell means always
        (smooth mode only).

    Rig (`RigConfig`):

    damping_frame: "elastic" (physical): the damping acts on the velocities relative to the
        nominal rigid rotation (the deformation rates), no force in steady rotation.
        "absolute" (reference): the group's modal damping on absolute velocities, a viscous
        brake proportional to speed (1.78 kN of mean mesh force at 40 rps and 0 N m on the
        spur rig; model notes section 6).

    Profile deviations (`DeviationConventions`, docs/excitation.md):

    deviation_grid (`.grid`): "roll" (physical): the draw's profile points uniform in the
        normalised roll distance (Eq. 14 exact at every contact point). "radius"
        (reference): rows uniform in radius from the initial contact point to the tip.
    deviation_interpolation (`.interpolation`): "linear" (physical) or "spline"
        (reference: the not-a-knot cubic spline, MATLAB `spline`).
    excitation_phase (`.excitation_phase`): the phase the error force is looked up by.
        "mesh" (physical): the phase of the mesh stiffness. "nominal" (reference): the
        nominal input-shaft angle, while the stiffness follows the pinion's state (about 9 %
        of the DIN 7 level at 40 rps, 10 N m).

    Tolerances (`ProfileErrorSpec.source`, gearjax.mesh.tolerances):

    tolerance_source: the table of f_Ha, f_f and the random amplitude per grade. "bgu":
        the group's model's table (its "DIN 3962" labels; model notes section 3), today's
        default of every preset, the physical one included (it is a table of numbers, not
        a model; the numbers do not change). "iso1328-2013" (class A) or "iso1328-1995"
        (class Q): the ISO formulas.

    Faults (`gearjax.mesh.faults`, docs/faults.md; lowered into the fault specs one builds,
    `fault_fields(kind)`: a fault is the user's spec, the preset does not change it):

    through_face_contact (`FaceFault.contact` of a through-face fault, band_mm None):
        "lost" (physical default: the recessed slices carry no load in the cut), "kept"
        (they stay in contact, the recess a profile deviation) or "bgu" (reference, spur
        pairs only: sections as "kept" and the displacement -h (1 - cos 2 pi rho) / 2).
    breakage_model (`ToothBreakage.model`): "slices" (physical: the paper's independent
        slices, Eq. 5) or "beam" (reference: the chipped tooth stays one beam of shrinking
        width).
    """

    tip_relief_convention: str = "removal"
    inertia_formula: str = "disc"
    gms_path: str = "line_of_action"
    load_angle: str = "local"
    gms_sampling: Optional[str] = None
    damping_frame: str = "elastic"
    deviation_grid: str = "roll"
    deviation_interpolation: str = "linear"
    excitation_phase: str = "mesh"
    tolerance_source: str = "bgu"
    through_face_contact: str = "lost"
    breakage_model: str = "slices"

    def __post_init__(self):
        for name, options in CONVENTION_CHOICES.items():
            v = getattr(self, name)
            if v is None and None in options:
                continue
            _checks.choice(name, v, tuple(o if o is not None else "None" for o in options))

    # ------------------------------------------------------------------ the two models
    @classmethod
    def physical(cls) -> "Conventions":
        """The physical model: the defaults of every preset but `bgu_spur_17_38`."""
        return cls()

    @classmethod
    def reference(cls) -> "Conventions":
        """The group's public spur model (the `bgu_spur_17_38` preset)."""
        return cls(tip_relief_convention="bgu", inertia_formula="bgu", gms_path="reference",
                   load_angle="pressure", gms_sampling="point", damping_frame="absolute",
                   deviation_grid="radius", deviation_interpolation="spline", excitation_phase="nominal",
                   tolerance_source="bgu", through_face_contact="bgu", breakage_model="beam")

    def replace(self, **fields) -> "Conventions":
        """A copy with some fields changed (validated again; ValueError naming an unknown one)."""
        unknown = set(fields) - set(CONVENTION_CHOICES)
        if unknown:
            raise ValueError(f"unknown convention field(s): {', '.join(sorted(unknown))}; "
                             f"valid fields: {', '.join(CONVENTION_CHOICES)}")
        return dataclasses.replace(self, **fields)

    @classmethod
    def coerce(cls, value: Union["Conventions", Mapping, str, None],
               base: Optional["Conventions"] = None) -> "Conventions":
        """A `Conventions` from a value: itself; None (the base); "physical" or "reference";
        or a dict of single-field overrides of the base (default the physical one)."""
        base = cls.physical() if base is None else base
        if value is None:
            return base
        if isinstance(value, cls):
            return value
        if isinstance(value, str):
            _checks.choice("conventions", value, ("physical", "reference"))
            return cls.physical() if value == "physical" else cls.reference()
        if isinstance(value, Mapping):
            return base.replace(**dict(value))
        raise ValueError(f"conventions must be a Conventions, a dict of its fields, 'physical' or 'reference', "
                         f"got {type(value).__name__}")

    @property
    def name(self) -> str:
        """"physical", "reference", or "custom" (any other mix)."""
        if self == Conventions.physical():
            return "physical"
        if self == Conventions.reference():
            return "reference"
        return "custom"

    def differences(self, other: Optional["Conventions"] = None) -> dict:
        """{field: (self's value, other's value)} where they differ (other: the physical)."""
        other = Conventions.physical() if other is None else other
        return {f: (getattr(self, f), getattr(other, f)) for f in CONVENTION_CHOICES
                if getattr(self, f) != getattr(other, f)}

    def as_dict(self) -> dict:
        return {f: getattr(self, f) for f in CONVENTION_CHOICES}

    # ------------------------------------------------------------------ lowering
    def _lowered(self, obj: str) -> dict:
        """The fields of one lowered object (`LOWERING`)."""
        return {k: getattr(self, f) for k, f in LOWERING[obj].items()}

    def geometry_fields(self) -> dict:
        """`GearPairConfig` fields."""
        return self._lowered("geometry")

    def gms_fields(self) -> dict:
        """`GMSOptions` fields."""
        return self._lowered("gms")

    def rig_fields(self) -> dict:
        """`RigConfig` fields."""
        return self._lowered("rig")

    def deviation_fields(self) -> dict:
        """`DeviationConventions` fields."""
        return self._lowered("deviations")

    def profile_error_fields(self) -> dict:
        """`ProfileErrorSpec` fields (its `conventions` are `deviation_fields()`'s object)."""
        return self._lowered("profile_errors")

    def fault_fields(self, kind: str) -> dict:
        """Fields of a fault spec of kind "through" (a through-face `FaceFault`, band_mm
        None: its contact), "breakage" (`ToothBreakage`: its model) or any other fault
        kind (none)."""
        _checks.choice("kind", kind, ("through", "breakage", "spall", "face", "missing", "destruction", "crack"))
        if kind == "through":
            return {"contact": self.through_face_contact}
        if kind == "breakage":
            return {"model": self.breakage_model}
        return {}

    def lowered(self) -> dict:
        """Every object's fields: {"geometry", "gms", "rig", "deviations", "profile_errors",
        "through", "breakage"} -> fields."""
        return {"geometry": self.geometry_fields(), "gms": self.gms_fields(), "rig": self.rig_fields(),
                "deviations": self.deviation_fields(), "profile_errors": self.profile_error_fields(),
                "through": self.fault_fields("through"), "breakage": self.fault_fields("breakage")}
