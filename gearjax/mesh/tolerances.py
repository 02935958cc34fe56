"""Profile tolerances per quality grade (inputs of the profile-error model, Eq. 14).

Sources (`source=`):

- ``"bgu"`` (default): the per-grade vectors of the group's public spur model
  (genSurfQualityErrs, labelled there "DIN 3962", grades 1-12; grade 0 = no errors),
  read from that public library (PHM laboratory, Ben-Gurion University; Matania et al.,
  arXiv:2410.05073). They do not depend on module or diameter. Their f_Ha / f_f labels
  may be swapped relative to DIN 3962-1 (whose module 1-2 mm table reads f_f = 1, 1.5, 2,
  3, 4.5, 6 and f_Ha = 1, 1.5, 2, 3, 4, 5 um for Q1-Q6); we keep the model's labels.
- ``"iso1328-2013"``: ISO 1328-1:2013, Sec. 5.3 formulae, flank tolerance classes
  A = 1..11, evaluated at the actual normal module and reference diameter.
- ``"iso1328-1995"``: ISO 1328-1:1995, accuracy grades Q = 0..12, formulae evaluated at
  the geometric means of the standard's module and diameter range bounds.

The random (roughness) amplitude `Err` of Eq. 14 is not defined by either ISO edition;
for the ISO sources we use the "bgu" vector at the same grade number (grade 0 of ISO
1995 uses the bgu grade-1 value, the finest defined; documented choice, not a standard).
All returned values are in micrometres.
"""
from __future__ import annotations

import bisect
import dataclasses
import math
from typing import Optional

from .. import _checks

__all__ = ["ProfileTolerances", "profile_tolerances", "SOURCES", "BGU_F_HA_UM", "BGU_F_F_UM",
           "BGU_RANDOM_UM", "iso_round"]

SOURCES = ("bgu", "iso1328-2013", "iso1328-1995")

# Group's public spur model (genSurfQualityErrs), index = grade - 1, grades 1..12 [um].
# Source: the group's public spur-gear library (arXiv:2410.05073), "DIN 3962" labels of that model.
BGU_F_HA_UM = (1.0, 1.5, 2.0, 3.0, 4.5, 6.0, 9.0, 12.0, 18.0, 28.0, 45.0, 71.0)
BGU_F_F_UM = (1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 11.0, 16.0, 22.0, 36.0, 56.0, 90.0)
# noise coefficient c = [2, 4, ..., 230] / 100 um (same source), uniform on [-c, c].
BGU_RANDOM_UM = (0.02, 0.04, 0.06, 0.08, 0.10, 0.20, 0.30, 0.40, 0.60, 1.00, 1.50, 2.30)

# ISO 1328-1:2013 scope (clause 1; also the BS ISO 1328-1:2013 abstract):
# 0.5 mm <= m_n <= 70 mm, 5 mm <= d <= 15 000 mm, beta <= 45 deg (also 5 <= z <= 1000,
# 4 mm <= b <= 1200 mm, not checked here: this function gets no z or b).
ISO2013_MODULE_MM = (0.5, 70.0)
ISO2013_DIAMETER_MM = (5.0, 15000.0)
ISO2013_HELIX_MAX_DEG = 45.0
ISO2013_CLASSES = (1, 11)

# ISO 1328-1:1995 range bounds of its tolerance tables [mm] (the standard's scope: 0.5-70 mm,
# 5-10 000 mm); accuracy grades 0..12.
ISO1995_MODULE_BOUNDS_MM = (0.5, 2.0, 3.5, 6.0, 10.0, 16.0, 25.0, 40.0, 70.0)
ISO1995_DIAMETER_BOUNDS_MM = (5.0, 20.0, 50.0, 125.0, 280.0, 560.0, 1000.0, 1600.0, 2500.0,
                              4000.0, 6000.0, 8000.0, 10000.0)
ISO1995_GRADES = (0, 12)


@dataclasses.dataclass(frozen=True)
class ProfileTolerances:
    """Profile tolerances of one wheel [um].

    f_Ha_um: profile slope (angle) deviation f_Ha; f_f_um: profile form deviation f_f
    (f_fa); random_amplitude_um: Err of Eq. 14 (uniform on [-Err, Err]); F_a_um: total
    profile deviation (ISO 1328-1:2013 only, else None).
    """

    f_Ha_um: float
    f_f_um: float
    random_amplitude_um: float
    F_a_um: Optional[float]
    source: str
    grade: int

    @property
    def is_zero(self) -> bool:
        return self.f_Ha_um == 0.0 and self.f_f_um == 0.0 and self.random_amplitude_um == 0.0


def iso_round(v: float) -> float:
    """Rounding rule of ISO 1328-1:2013 and ISO 1328-1:1995 :
    above 10 um to the integer, 5 to 10 um to 0.5 um, under 5 um to 0.1 um (halves up)."""
    q = 1.0 if v > 10.0 else (0.5 if v >= 5.0 else 0.1)
    return round(math.floor(v / q + 0.5 + 1e-9) * q, 1)


def _grade(grade, lo: int, hi: int, source: str) -> int:
    return _checks.integer("grade", grade, lo, hi, note=f"source {source}")


def _in(name: str, v: float, lo: float, hi: float, what: str) -> None:
    _checks.number(name, v, lo, hi, unit="mm", note=what)


def _range_mean(v: float, bounds, name: str) -> float:
    """Geometric mean of the ISO 1328-1:1995 range holding v (ranges (b_i, b_i+1], the
    first one closed at its lower bound)."""
    _in(name, v, bounds[0], bounds[-1], "ISO 1328-1:1995 scope")
    i = max(bisect.bisect_left(bounds, v) - 1, 0)
    return math.sqrt(bounds[i] * bounds[i + 1])


def profile_tolerances(grade: int, module_mm: float, diameter_mm: float, source: str = "bgu",
                       helix_angle_deg: float = 0.0, *, f_Ha_um: Optional[float] = None,
                       f_f_um: Optional[float] = None,
                       random_amplitude_um: Optional[float] = None) -> ProfileTolerances:
    """Profile tolerances [um] of one wheel.

    grade: quality grade / class (bgu 0-12 with 0 = no errors; ISO 2013 1-11; ISO 1995 0-12).
    module_mm: normal module m_n [mm]; diameter_mm: reference diameter d [mm];
    helix_angle_deg: helix angle (only the ISO 2013 scope check uses it).
    f_Ha_um, f_f_um, random_amplitude_um: overrides (>= 0 um) of the tabulated values.
    Raises ValueError naming the offending field.
    """
    _checks.choice("source", source, SOURCES)
    m = _checks.number("module_mm", module_mm, 0.0, None, lo_open=True, unit="mm")
    d = _checks.number("diameter_mm", diameter_mm, 0.0, None, lo_open=True, unit="mm")
    beta = _checks.number("helix_angle_deg", helix_angle_deg, 0.0, 90.0, hi_open=True, unit="deg")
    F_a = None
    if source == "bgu":
        g = _grade(grade, 0, 12, source)
        if g == 0:      # reference model: q = 0 means no errors at all
            fha = ff = rnd = 0.0
        else:
            fha, ff, rnd = BGU_F_HA_UM[g - 1], BGU_F_F_UM[g - 1], BGU_RANDOM_UM[g - 1]
    elif source == "iso1328-2013":
        g = _grade(grade, *ISO2013_CLASSES, source)
        _in("module_mm", m, *ISO2013_MODULE_MM, "ISO 1328-1:2013 scope")
        _in("diameter_mm", d, *ISO2013_DIAMETER_MM, "ISO 1328-1:2013 scope")
        _checks.number("helix_angle_deg", beta, 0.0, ISO2013_HELIX_MAX_DEG, unit="deg", note="ISO 1328-1:2013 scope")
        step = math.sqrt(2.0) ** (g - 5)
        fha_raw = (0.4 * m + 0.001 * d + 4.0) * step        # ISO 1328-1:2013 Eq. (f_HaT)
        ff_raw = (0.55 * m + 5.0) * step                     # ISO 1328-1:2013 Eq. (f_faT)
        F_a = iso_round(math.hypot(fha_raw, ff_raw))         # F_aT = sqrt(f_HaT^2 + f_faT^2), unrounded inputs
        fha, ff = iso_round(fha_raw), iso_round(ff_raw)
        rnd = BGU_RANDOM_UM[g - 1]                           # not in ISO: bgu value, same grade
    else:
        g = _grade(grade, *ISO1995_GRADES, source)
        mm = _range_mean(m, ISO1995_MODULE_BOUNDS_MM, "module_mm")
        dm = _range_mean(d, ISO1995_DIAMETER_BOUNDS_MM, "diameter_mm")
        step = 2.0 ** (0.5 * (g - 5))                        # unrounded Q5 value x 2^(0.5(Q-5))
        ff = iso_round((2.5 * math.sqrt(mm) + 0.17 * math.sqrt(dm) + 0.5) * step)  # ISO 1328-1:1995 f_fa
        fha = iso_round((2.0 * math.sqrt(mm) + 0.14 * math.sqrt(dm) + 0.5) * step)  # ISO 1328-1:1995 f_Ha
        rnd = BGU_RANDOM_UM[max(g, 1) - 1]                   # not in ISO: bgu value, same grade
    for name, ov in (("f_Ha_um", f_Ha_um), ("f_f_um", f_f_um), ("random_amplitude_um", random_amplitude_um)):
        _checks.number(name, ov, 0.0, None, unit="um", optional=True)
    fha = float(f_Ha_um) if f_Ha_um is not None else float(fha)
    ff = float(f_f_um) if f_f_um is not None else float(ff)
    rnd = float(random_amplitude_um) if random_amplitude_um is not None else float(rnd)
    return ProfileTolerances(f_Ha_um=fha, f_f_um=ff, random_amplitude_um=rnd, F_a_um=F_a,
                             source=source, grade=g)
