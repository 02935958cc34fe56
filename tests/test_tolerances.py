"""Profile tolerances: ISO 1328-1:2013 / :1995 formulae and the group's per-grade values."""
import json

import pytest

from gearjax.cli.app import main
from gearjax.mesh.tolerances import iso_round, profile_tolerances


@pytest.mark.parametrize("cls, f_fa, f_Ha, F_a", [(5, 6.5, 5.5, 8.5), (7, 13.0, 11.0, 17.0)])
def test_iso2013_m3_d54(cls, f_fa, f_Ha, F_a):
    t = profile_tolerances(cls, 3.0, 54.0, "iso1328-2013")
    assert (t.f_f_um, t.f_Ha_um, t.F_a_um) == (f_fa, f_Ha, F_a)
    assert t.random_amplitude_um == [0.10, 0.30][cls == 7]      # bgu vector at the same grade


def test_iso2013_steps_by_sqrt2_between_classes():
    # unrounded values double every two classes; rounded at class 9: f_fa = 6.65 * 4 = 26.6 -> 27
    assert profile_tolerances(9, 3.0, 54.0, "iso1328-2013").f_f_um == 27.0
    assert profile_tolerances(1, 3.0, 54.0, "iso1328-2013").f_f_um == 1.7      # 6.65 / 4 = 1.66


def test_iso1995_q7_m3_d54():
    t = profile_tolerances(7, 3.0, 54.0, "iso1328-1995")
    assert (t.f_f_um, t.f_Ha_um) == (12.0, 10.0)
    # any m in (2, 3.5] and d in (50, 125] gives the same (range geometric means)
    t2 = profile_tolerances(7, 2.1, 120.0, "iso1328-1995")
    assert (t2.f_f_um, t2.f_Ha_um) == (12.0, 10.0)
    # next module range (3.5, 6]: m = sqrt(21) -> f_fa = (2.5*2.1407+0.17*8.8917+0.5)*2 = 14.7 -> 15
    assert profile_tolerances(7, 4.0, 54.0, "iso1328-1995").f_f_um == 15.0


def test_bgu_values():
    t = profile_tolerances(7, 3.0, 54.0)
    assert (t.f_Ha_um, t.f_f_um, t.random_amplitude_um, t.F_a_um) == (9.0, 11.0, 0.3, None)
    t12 = profile_tolerances(12, 3.0, 54.0, "bgu")
    assert (t12.f_Ha_um, t12.f_f_um, t12.random_amplitude_um) == (71.0, 90.0, 2.3)
    assert profile_tolerances(0, 3.0, 54.0).is_zero


def test_overrides():
    t = profile_tolerances(7, 3.0, 54.0, f_Ha_um=2.0, random_amplitude_um=0.0)
    assert (t.f_Ha_um, t.f_f_um, t.random_amplitude_um) == (2.0, 11.0, 0.0)


def test_iso_round():
    assert iso_round(10.5) == 11.0 and iso_round(10.0) == 10.0 and iso_round(9.74) == 9.5
    assert iso_round(5.0) == 5.0 and iso_round(4.96) == 5.0 and iso_round(4.94) == 4.9


@pytest.mark.parametrize("kw, field", [
    (dict(grade=12, source="iso1328-2013"), "grade"),
    (dict(grade=0, source="iso1328-2013"), "grade"),
    (dict(grade=13, source="bgu"), "grade"),
    (dict(grade=-1, source="iso1328-1995"), "grade"),
    (dict(grade=7.5), "grade"),
    (dict(f_Ha_um=-1.0), "f_Ha_um"),
    (dict(f_f_um=-0.1), "f_f_um"),
    (dict(random_amplitude_um=-0.1), "random_amplitude_um"),
    (dict(module_mm=0.4, source="iso1328-2013"), "module_mm"),
    (dict(module_mm=71.0, source="iso1328-1995"), "module_mm"),
    (dict(diameter_mm=16000.0, source="iso1328-2013"), "diameter_mm"),
    (dict(diameter_mm=4.0, source="iso1328-1995"), "diameter_mm"),
    (dict(diameter_mm=10001.0, source="iso1328-1995"), "diameter_mm"),
    (dict(helix_angle_deg=46.0, source="iso1328-2013"), "helix_angle_deg"),
    (dict(module_mm=-3.0), "module_mm"),
    (dict(source="din3962"), "source"),
])
def test_bad_input(kw, field):
    args = dict(grade=7, module_mm=3.0, diameter_mm=54.0)
    args.update(kw)
    with pytest.raises(ValueError, match=field):
        profile_tolerances(**args)


def test_cli(capsys):
    assert main(["tolerances", "7", "3", "54", "--source", "iso1328-2013", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["f_f_um"], out["f_Ha_um"], out["F_a_um"]) == (13.0, 11.0, 17.0)
    assert main(["tolerances", "12", "3", "54", "--source", "iso1328-2013"]) == 2
    assert "grade" in capsys.readouterr().err
    assert main(["tolerances", "7", "3", "54", "--source", "nope"]) == 2
    assert main(["tolerances", "7", "0.2", "54", "--source", "iso1328-1995"]) == 2
