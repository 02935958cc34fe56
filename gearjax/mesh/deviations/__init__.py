"""Per-tooth profile deviations of both wheels: random draws (paper Sec. 2.6, Eqs. 14-17)
and explicit (measured or replayed) deviation matrices.

Random draws. For each tooth of each wheel (paper Sec. 2.6; the per-tooth scatter as the group's public spur model, arXiv:2410.05073):

    e(ds) = f_Ha ds + (f_f / 2) sin(2 pi n ds + phi) + Err rand(ds)        (Eq. 14)

with ds in [0, 1] the normalised roll coordinate of the contact point on that wheel,
0 at its initial contact point (ICP) and 1 at its tip:

    s = sqrt(r^2 - r_b^2),  ds = (s - s_ICP) / (s_tip - s_ICP)              (Eqs. 15, 16)

and the mesh error e = e_pinion + e_gear (Eq. 17). Per tooth, f_Ha, f_f and n are drawn
uniform on nominal * [1 - scatter, 1 + scatter] (scatter 0.1), phi uniform on [-pi, pi],
and rand iid uniform on [-1, 1] at n_profile points of the profile grid. The nominal n is
2.5 for fewer than 20 teeth, else 3.5 (the reference's rule of thumb). Errors are constant
along the face width; an optional per-tooth helix slope deviation f_Hbeta (ISO 1328-1)
adds f_Hbeta (zeta - 1/2) at the axial fraction zeta of the face. All stored values are in
metres. The group's model draws the same distribution: fitting Eq. 14 to each column of
its DIN7 draw (tests/data/bgu-spur/s17_38_din7_seed11_errs_*_um.csv, rows uniform in
radius, s = roll fraction) leaves residuals <= 0.37 um (its Err is 0.3 um) with f_Ha in
8.2-9.9 um, f_f in 9.9-12.1 um and n in 2.28-2.72 / 3.15-3.83 (pinion / gear): nominal
9 / 11 um, 2.5 / 3.5, +-10 %.

How deviations become a force is set by `DeviationConventions` (docs/excitation.md):
the profile grid of a draw ("roll": n_profile points uniform in ds, the deterministic
terms evaluated exactly at each contact point — the physical default; "radius": rows
uniform in radius, as the group's model samples its matrices), the interpolation between
points ("linear"; "spline": not-a-knot cubic, as the group's model) and the phase that
the error force follows ("mesh": the same contact phase as the mesh stiffness, physical;
"nominal": the nominal input-shaft angle, as the group's model).

Explicit deviations (`ToothDeviations`, `tooth_deviations`, `load_deviations`): per-tooth
matrices (points along the profile x teeth) with their profile coordinate stated:
"roll" (rows uniform in ds from the ICP to the tip), "radius" (rows uniform in radius
from the ICP to the tip) or "reference" (the group's model's matrices as it applies
them: rows uniform in radius, the gear's stored flipped — row 0 at its tip, because a
new contact starts at the pinion's root and the gear's tip — and row i meeting at the
time fraction i / (n - 1) of the pair's contact, whatever the GMS path).

The package's modules, one idea each: `_spec` (`DeviationConventions`, `ProfileErrorSpec`
and the tolerances they give), `_draws` (the random draws of Eq. 14 and their
evaluation), `_coordinates` (profile and row coordinates of a contact), `_explicit`
(`ToothDeviations`: building, reading and writing explicit deviations).
"""
from ._coordinates import profile_coordinates, row_coordinates, row_positions  # noqa: F401
from ._draws import (ProfileErrors, WheelErrors, check_key, draw_profile_errors, draw_with_args, e_wheel,  # noqa: F401
                     ideal_profile_errors, profile_draw_args, wheel_profiles)
from ._explicit import ToothDeviations, deviations_from_errors, load_deviations, save_deviations, tooth_deviations
from ._spec import (PROFILE_COORDINATES, DeviationConventions, ProfileErrorSpec, _geometry_numbers,  # noqa: F401
                    helix_slope_tolerance_um)

__all__ = ["ProfileErrorSpec", "WheelErrors", "ProfileErrors", "draw_profile_errors", "e_wheel",
           "wheel_profiles", "profile_coordinates", "check_key", "ideal_profile_errors",
           "DeviationConventions", "ToothDeviations", "tooth_deviations",
           "deviations_from_errors", "load_deviations", "save_deviations", "row_coordinates",
           "helix_slope_tolerance_um", "PROFILE_COORDINATES"]
