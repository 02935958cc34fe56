"""`gearjax.conventions.Conventions`: one object for every switch between the group's
spur model (the reference) and the physical model, lowered by the presets into the
objects' fields. Cheap: configs only, no GMS, no simulation."""
import ast
import dataclasses
from pathlib import Path

import pytest

from gearjax import presets
from gearjax.conventions import CONVENTION_CHOICES, Conventions
from gearjax.dynamics.train import RigConfig, TrainConfig
from gearjax.mesh.deviations import DeviationConventions, ProfileErrorSpec
from gearjax.mesh.faults import FaceFault, ToothBreakage
from gearjax.mesh.geometry import GearPairConfig
from gearjax.mesh.stiffness import GMSOptions, PaperGMS
from gearjax.mesh.tolerances import SOURCES

# The lowered fields of every preset as the code gave them before the Conventions object
# (read from gearjax/presets.py at 10a3877 and checked by running it): per stage the
# geometry's (tip_relief_convention, inertia_formula), the GMS options' (path, load_angle,
# sampling), the rig's damping_frame, the deviation conventions (grid, interpolation,
# excitation_phase), and profile_errors_for's tolerance source.
PHYSICAL_FIELDS = dict(geometry=("removal", "disc"), gms=("line_of_action", "local", None), damping_frame="elastic",
                       deviations=("roll", "linear", "mesh"), source="bgu")
BEFORE = {
    "bgu_spur_17_38": dict(geometry=("bgu", "bgu"), gms=("reference", "pressure", "point"), damping_frame="absolute",
                           deviations=("radius", "spline", "nominal"), source="bgu"),
    "khk": PHYSICAL_FIELDS,
    "ross_62_62": PHYSICAL_FIELDS,
    "phm09_helical": PHYSICAL_FIELDS,
}
# bgu_spur_17_38's geometry as it was written before (its conventions among its fields)
BGU_SPUR_BEFORE = dict(module_mm=3.0, teeth_pinion=17, teeth_gear=38, face_width_mm=15.0,
                       pressure_angle_deg=20.0, helix_angle_deg=0.0, bore_radius_mm=10.0,
                       tip_relief=True, tip_relief_length_mm=1.0, tip_relief_depth_um=1000.0,
                       tip_relief_convention="bgu", youngs_modulus_gpa=210.0, poisson_ratio=0.3,
                       density_kg_m3=7840.0, inertia_formula="bgu")


def test_every_preset_is_listed():
    assert set(BEFORE) == set(presets.preset_names())


@pytest.mark.parametrize("name", sorted(BEFORE))
def test_each_preset_lowers_to_the_fields_it_had(name):
    want = BEFORE[name]
    train = presets.get_train(name)
    for j, st in enumerate(train.stages):
        g = presets.get_preset(name, j)
        assert g == st.geometry
        assert (g.tip_relief_convention, g.inertia_formula) == want["geometry"]
        assert (st.gms.path, st.gms.load_angle, st.gms.sampling) == want["gms"]
        assert (st.deviations.grid, st.deviations.interpolation, st.deviations.excitation_phase) \
            == want["deviations"]
    assert train.rig == RigConfig(damping_frame=want["damping_frame"])
    path, load_angle, sampling = want["gms"]
    assert presets.gms_options_for(name) == GMSOptions(path=path, load_angle=load_angle, sampling=sampling)
    assert presets.gms_options_for(name, mode="paper") == GMSOptions(method=PaperGMS(), path=path,
                                                                     load_angle=load_angle, sampling=sampling)
    grid, interp, phase = want["deviations"]
    dev = DeviationConventions(grid=grid, interpolation=interp, excitation_phase=phase)
    assert presets.deviation_conventions_for(name) == dev
    assert presets.profile_errors_for(name, grade=7) == ProfileErrorSpec(grade=7, source=want["source"],
                                                                         conventions=dev)


def test_the_objects_are_the_ones_built_before():
    """The whole objects, not only the convention fields, equal those of the old spelling."""
    ref = presets.get_train("bgu_spur_17_38")
    assert ref.stages[0].geometry == GearPairConfig(**BGU_SPUR_BEFORE)
    assert ref.stages[0].gms == GMSOptions(path="reference", load_angle="pressure", sampling="point")
    assert ref.stages[0].deviations == DeviationConventions.reference()
    assert ref.rig == RigConfig(damping_frame="absolute")
    for name in ("khk", "ross_62_62", "phm09_helical"):
        p, t = presets.preset(name), presets.get_train(name)
        for stage, st in zip(p.stages, t.stages):     # the physical presets never named a convention
            assert not set(dict(stage)) & set(Conventions().geometry_fields())
            assert st.geometry == GearPairConfig(**dict(stage))
            assert st.gms == GMSOptions() and st.deviations == DeviationConventions()
        assert t.rig == RigConfig()


def test_reference_preset_and_physical_others():
    for name in presets.preset_names():
        want = Conventions.reference() if name == "bgu_spur_17_38" else Conventions.physical()
        assert presets.preset(name).conventions == want
        assert presets.get_train(name).conventions == want
        assert want.name == ("reference" if name == "bgu_spur_17_38" else "physical")
    assert Conventions() == Conventions.physical()
    assert Conventions.reference().replace(damping_frame="elastic").name == "custom"


def test_the_reference_differs_in_every_field_but_the_tolerance_table():
    diff = Conventions.reference().differences()
    assert set(diff) == set(CONVENTION_CHOICES) - {"tolerance_source"}
    assert Conventions.physical().differences() == {}


def test_single_field_override_changes_that_field_only():
    ref = presets.get_train("bgu_spur_17_38")
    t = presets.get_train("bgu_spur_17_38", conventions={"damping_frame": "elastic"})
    assert t.rig == RigConfig(damping_frame="elastic")
    assert t.stages == ref.stages
    assert t.conventions == Conventions.reference().replace(damping_frame="elastic")
    assert t.conventions.differences(Conventions.reference()) == {"damping_frame": ("elastic", "absolute")}
    # a geometry field: only the geometry's field moves
    t = presets.get_train("bgu_spur_17_38", conventions={"inertia_formula": "disc"})
    assert t.stages[0].geometry == ref.stages[0].geometry.replace(inertia_formula="disc")
    assert (t.stages[0].gms, t.stages[0].deviations, t.rig) == (ref.stages[0].gms, ref.stages[0].deviations, ref.rig)
    # a whole Conventions or its name replaces the preset's
    assert presets.get_train("khk", conventions=Conventions.reference()).rig.damping_frame == "absolute"
    phys = presets.get_train("bgu_spur_17_38", conventions="physical")
    assert phys.conventions == Conventions.physical()
    assert phys.stages[0].gms == GMSOptions() and phys.rig == RigConfig()


def _alternative(field, value):
    return next(v for v in CONVENTION_CHOICES[field] if v != value)


@pytest.mark.parametrize("field", sorted(CONVENTION_CHOICES))
def test_each_field_lowers_to_one_objects_field(field):
    base = Conventions.reference()
    other = base.replace(**{field: _alternative(field, getattr(base, field))})
    a, b = base.lowered(), other.lowered()
    changed = [(obj, k) for obj in a for k in a[obj] if a[obj][k] != b[obj][k]]
    assert len(changed) == 1, changed
    assert other.differences(base) == {field: (getattr(other, field), getattr(base, field))}


def test_geometry_override_and_explicit_objects_are_recorded():
    t = presets.get_train("khk", tip_relief_convention="bgu")
    assert t.stages[0].geometry.tip_relief_convention == "bgu"
    assert t.conventions == Conventions.physical().replace(tip_relief_convention="bgu")
    t = presets.get_train("bgu_spur_17_38", rig=RigConfig())       # a rig given is used as it is
    assert t.rig == RigConfig() and t.conventions.damping_frame == "elastic"
    assert presets.get_train("phm09_helical", stage=1, inertia_formula="bgu").conventions is None   # stages differ


@pytest.mark.parametrize("bad, field", [
    (dict(damping_frame="viscous"), "damping_frame"),
    (dict(tip_relief_convention="iso"), "tip_relief_convention"),
    (dict(gms_sampling="mean"), "gms_sampling"),
    (dict(tolerance_source="din"), "tolerance_source"),
    (dict(breakage_model=1), "breakage_model"),
])
def test_bad_values_name_the_field_and_its_values(bad, field):
    with pytest.raises(ValueError, match=field) as e:
        Conventions(**bad)
    assert all(str(v) in str(e.value) for v in CONVENTION_CHOICES[field] if v is not None)
    with pytest.raises(ValueError, match=field):
        Conventions.reference().replace(**bad)
    with pytest.raises(ValueError, match=field):
        presets.get_train("khk", conventions=bad)


def test_bad_conventions_values():
    with pytest.raises(ValueError, match="unknown convention field.*path"):
        Conventions().replace(path="reference")
    with pytest.raises(ValueError, match="unknown convention field"):
        presets.get_train("bgu_spur_17_38", conventions={"grid": "roll"})
    with pytest.raises(ValueError, match="conventions"):
        presets.get_train("khk", conventions="group")
    with pytest.raises(ValueError, match="conventions must be"):
        presets.get_train("khk", conventions=3)
    with pytest.raises(ValueError, match="conventions must be a Conventions"):
        TrainConfig(stages=presets.get_train("khk").stages, conventions="physical")
    with pytest.raises(ValueError, match="kind"):
        Conventions().fault_fields("dent")


def test_the_choices_are_the_objects_valid_values():
    """Each value of CONVENTION_CHOICES builds its object (the bottom layer names them itself)."""
    spur = presets.get_preset("bgu_spur_17_38")
    for v in CONVENTION_CHOICES["tip_relief_convention"]:
        assert spur.replace(tip_relief_convention=v).tip_relief_convention == v
    for v in CONVENTION_CHOICES["inertia_formula"]:
        assert spur.replace(inertia_formula=v).inertia_formula == v
    for conv in (Conventions(gms_path=p, load_angle=a, gms_sampling=s) for p in CONVENTION_CHOICES["gms_path"]
                 for a in CONVENTION_CHOICES["load_angle"] for s in CONVENTION_CHOICES["gms_sampling"]):
        assert GMSOptions(**conv.gms_fields()).path == conv.gms_path
    for v in CONVENTION_CHOICES["damping_frame"]:
        assert RigConfig(**Conventions(damping_frame=v).rig_fields()).damping_frame == v
    for g in CONVENTION_CHOICES["deviation_grid"]:
        for i in CONVENTION_CHOICES["deviation_interpolation"]:
            for ph in CONVENTION_CHOICES["excitation_phase"]:
                c = Conventions(deviation_grid=g, deviation_interpolation=i, excitation_phase=ph)
                assert dataclasses.astuple(DeviationConventions(**c.deviation_fields())) == (g, i, ph)
    assert CONVENTION_CHOICES["tolerance_source"] == SOURCES
    for v in CONVENTION_CHOICES["through_face_contact"]:
        f = FaceFault(depth_coef=0.5, band_mm=None, **Conventions(through_face_contact=v).fault_fields("through"))
        assert f.contact == v
    for v in CONVENTION_CHOICES["breakage_model"]:
        assert ToothBreakage(**Conventions(breakage_model=v).fault_fields("breakage")).model == v
    assert Conventions.reference().fault_fields("spall") == {}


def test_deviation_conventions_reference_is_the_lowering():
    assert DeviationConventions.reference() == DeviationConventions(**Conventions.reference().deviation_fields())
    assert DeviationConventions() == DeviationConventions(**Conventions.physical().deviation_fields())


def test_profile_errors_for_takes_conventions():
    ref = presets.profile_errors_for("khk", grade=7, conventions="reference")
    assert ref.conventions == DeviationConventions.reference() and ref.source == "bgu"
    iso = presets.profile_errors_for("khk", grade=7, conventions={"tolerance_source": "iso1328-2013"})
    assert iso.source == "iso1328-2013" and iso.conventions == DeviationConventions()
    own = presets.profile_errors_for("bgu_spur_17_38", grade=7, conventions=DeviationConventions())
    assert own.conventions == DeviationConventions()
    assert presets.profile_errors_for("khk", grade=5, source="iso1328-1995").source == "iso1328-1995"
    assert presets.deviation_conventions_for("khk", conventions="reference") == DeviationConventions.reference()
    assert presets.gms_options_for("khk", conventions="reference").path == "reference"


def test_train_conventions_keep_it_hashable_and_out_of_equality():
    a = presets.get_train("bgu_spur_17_38")
    b = TrainConfig(stages=a.stages, rig=a.rig)                # built by hand: no record
    assert b.conventions is None
    assert a == b and hash(a) == hash(b)
    assert "conventions" not in repr(a)
    assert dataclasses.replace(a, rig=a.rig.replace(zeta=0.02)).conventions == a.conventions
    assert hash(Conventions.reference()) == hash(Conventions.reference())


def test_conventions_module_imports_nothing_above_it():
    path = Path(presets.__file__).with_name("conventions.py")
    tree = ast.parse(path.read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                imported |= {(node.module or "") + ("." if node.module else "") + a.name for a in node.names}
            elif (node.module or "").startswith("gearjax"):
                imported.add(node.module)
        elif isinstance(node, ast.Import):
            imported |= {a.name for a in node.names if a.name.startswith("gearjax")}
    assert imported == {"_checks"}, imported
