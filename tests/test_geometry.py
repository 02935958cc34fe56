"""Geometry: derived quantities and validation of bad input."""
import math

import pytest

from gearjax.mesh.geometry import GearPairConfig
from gearjax.presets import get_preset


def test_khk_contact_ratios():
    s = get_preset("khk").summary()
    # Paper Sec. 2.5: the KHK pair has a total contact ratio of about 2.65.
    assert 2.60 <= s["total_contact_ratio"] <= 2.70
    # Hand calculation (ISO 21771): m_t = 2/cos 21.5 deg, alpha_t = atan(tan 20/cos 21.5).
    mt = 2.0 / math.cos(math.radians(21.5))
    assert s["transverse_module_mm"] == pytest.approx(mt, rel=1e-6)
    assert s["overlap_ratio"] == pytest.approx(20 * math.sin(math.radians(21.5)) / (2 * math.pi), rel=1e-6)


def test_spur_contact_ratio_closed_form():
    # The group's closed form (model notes Sec. 5) for addendum 1 m.
    z1, z2, a = 17, 38, math.radians(20)
    eps = (math.sqrt((z1 + 2) ** 2 - (z1 * math.cos(a)) ** 2) + math.sqrt((z2 + 2) ** 2 - (z2 * math.cos(a)) ** 2)
           - (z1 + z2) * math.sin(a)) / (2 * math.pi * math.cos(a))
    assert get_preset("bgu_spur_17_38").summary()["transverse_contact_ratio"] == pytest.approx(eps, rel=1e-6)


def test_bgu_masses_match_reference():
    # shared/reference/bgu-spur/README.md: 0.240236 / 1.20035 kg, J 7.81066e-5 / 1.94996e-3,
    # tilting inertia m (3R^2 + W^2) (no /12): 5.22693e-4 / 1.19699e-2 kg m^2.
    s = get_preset("bgu_spur_17_38").summary()
    assert s["pinion"]["mass_kg"] == pytest.approx(0.240236, rel=1e-5)
    assert s["gear"]["mass_kg"] == pytest.approx(1.20035, rel=1e-5)
    assert s["pinion"]["polar_inertia_kgm2"] == pytest.approx(7.81066e-5, rel=1e-5)
    assert s["gear"]["polar_inertia_kgm2"] == pytest.approx(1.94996e-3, rel=1e-5)
    assert s["pinion"]["tilt_inertia_kgm2"] == pytest.approx(5.22693e-4, rel=1e-5)
    assert s["gear"]["tilt_inertia_kgm2"] == pytest.approx(1.19699e-2, rel=1e-5)


def test_disc_inertia_formula_and_override():
    cfg = get_preset("khk")
    s = cfg.summary()["pinion"]
    r = s["pitch_radius_mm"] * 1e-3
    m = 7840 * math.pi * r**2 * 0.02
    assert s["mass_kg"] == pytest.approx(m, rel=1e-6)
    assert s["tilt_inertia_kgm2"] == pytest.approx(m * (3 * r**2 + 0.02**2) / 12, rel=1e-6)
    s2 = cfg.replace(mass_pinion_kg=1.0, polar_inertia_gear_kgm2=0.5).summary()
    assert s2["pinion"]["mass_kg"] == 1.0
    assert s2["pinion"]["polar_inertia_kgm2"] == pytest.approx(r**2 / 2, rel=1e-6)  # scales with mass
    assert s2["gear"]["polar_inertia_kgm2"] == 0.5


BAD = [
    (dict(teeth_pinion=5), "teeth_pinion"),
    (dict(teeth_gear=4), "teeth_gear"),
    (dict(teeth_pinion=10, teeth_gear=80, bore_radius_mm=3.0), "interference"),  # below the base tangency
    (dict(addendum_coef=0.3, dedendum_coef=0.6), "contact ratio"),
    (dict(helix_angle_deg=45.0), "helix_angle_deg"),
    (dict(helix_angle_deg=-1.0), "helix_angle_deg"),
    (dict(module_mm=0.0), "module_mm"),
    (dict(module_mm=-2.0), "module_mm"),
    (dict(face_width_mm=0.0), "face_width_mm"),
    (dict(tip_relief=True, tip_relief_depth_um=2500.0), "tip_relief_depth_um"),
    (dict(poisson_ratio=0.5), "poisson_ratio"),
    (dict(poisson_ratio=0.0), "poisson_ratio"),
    (dict(face_width_mm=float("nan")), "face_width_mm"),
    (dict(helix_angle_deg=float("nan")), "helix_angle_deg"),
    (dict(youngs_modulus_gpa=-1.0), "youngs_modulus_gpa"),
    (dict(bore_radius_mm=30.0), "bore_radius_mm"),
    (dict(teeth_pinion=20.5), "teeth_pinion"),
]


@pytest.mark.parametrize("kw,field", BAD)
def test_bad_geometry_names_field(kw, field):
    with pytest.raises(ValueError, match=field):
        get_preset("khk", **kw)


def test_unknown_preset():
    with pytest.raises(ValueError, match="preset"):
        get_preset("nope")


def test_unknown_field():
    with pytest.raises(ValueError, match="unknown geometry field"):
        GearPairConfig().replace(teeth=3)
