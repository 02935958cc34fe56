"""Mesh excitation force of the profile errors: sum_n k_n e_n (paper Sec. 2.6, Eq. 17).

Every slice n of every tooth pair in contact is a spring k_n loaded by the summed profile
error of its two flanks, e_n = e_pinion(ds_p(lam_n)) + e_gear(ds_g(lam_n)) (Eqs. 14-17),
where lam_n is the slice's position on the transverse path of contact (see
`gearjax.mesh.stiffness`). Errors are constant along the face width, so slice n of a pair
whose leading slice is at lam_lead sits at lam_n = lam_lead - zeta_n r,
r = eps_beta / eps_alpha, and only k'(lam_n) and e(lam_n) enter.

Because the force is linear in the two teeth's errors, each tooth contributes a curve
of its own over one pass through the mesh: for pinion tooth i and gear tooth j

    P_i(lam_lead) = sum_n k_n e_pinion,i(ds_p(lam_n)),   G_j(lam_lead) likewise [N].

"smooth" mode evaluates the sum as the exact integral (W / r) int_lo^hi k'(lam) e(lam)
dlam over the loaded interval (lo = clip(lam_lead - r, 0, 1), hi = clip(lam_lead, 0, 1))
through a running integral on a fine lam grid (a refinement of the stiffness table's
grid, so with e = const it reproduces `single_pair_stiffness` to rounding); "paper" mode
sums the Table-1 ceil-index slices (same masks as `stiffness.single_pair_stiffness`).

Mesh timing (as the group's reference model): tau = theta_p z_p / (2 pi) mesh periods; the
pair that engaged at integer mesh count m has lam_lead = (tau - m) / eps_alpha and teeth
(m mod z_p, m mod z_g), so the force repeats after the hunting period lcm(z_p, z_g)
meshes. A new pair's contact starts at the pinion's ICP (its root side, lam = 0) and the
gear's tip; the gear's profile coordinate runs the opposite way (ds_g = 1 at lam = 0).
Sign: a positive deviation is material added, so it adds compression: the contact force
is k_m delta + sum_n k_n e_n (Eq. 17, `gearjax.dynamics.ode`).

Two routes share the lam_lead tables and `MeshExcitation`:
- `ExcitationQuadrature` (draws with the physical `DeviationConventions()`): Eq. 14's
  slope and sine terms evaluated exactly at every contact point, the random term linear
  between its n_profile points uniform in ds;
- `DeviationQuadrature` (explicit `ToothDeviations`, and draws with any other
  conventions): per-tooth matrices of profile points; P_i = D[:, i] @ R, with R the
  stiffness-weighted interpolation (linear, or the group's model's not-a-knot spline)
  from the rows to the contact positions (`deviations.row_positions`).
The excitation's `lookup` ("mesh" or "nominal", `DeviationConventions.excitation_phase`)
tells `OdeModel` which phase to look the force up by. docs/excitation.md has the
conventions and their measured effect against the group's model.

Helix slope deviation (`ProfileErrorSpec.helix_slope`): slice n at axial fraction zeta_n
of the face gets f_Hbeta (zeta_n - 1/2); its force curve is f_Hbeta sum_n k_n (zeta_n - 1/2)
(zero for spur gears, where every slice is loaded at once: the deviation then only
moves the load's centre along the face, which this uniform-load mesh model does not
represent; see docs/excitation.md).

The package's modules, one idea each: `_force` (`MeshExcitation`, its force and the force
over a hunting period), `_quadrature` (`ExcitationQuadrature` of the analytic draws and the
shared lam_lead-grid helpers), `_deviation_quadrature` (`DeviationQuadrature` of explicit
deviation rows, `profile_weights`), `_build` (from a geometry and deviations or draws to
`MeshExcitation`s), `_maps` (the per-slice error map).
"""
from ..excitation_base import LOOKUPS
from ..stiffness import paper_slices
from ._build import (build_excitation, deviation_excitation, draw_excitations, mesh_excitation, quadrature_for,
                     train_excitations)
from ._deviation_quadrature import (DeviationQuadrature, apply_deviations, default_n_lead, deviation_quadrature,
                                    deviation_quadrature_for, profile_weights)
from ._force import MeshExcitation, force_over_hunting_period
from ._maps import ErrorMap, per_slice_error_map
from ._quadrature import ExcitationQuadrature, apply_quadrature, excitation_quadrature, excitation_tables, table_for

__all__ = ["MeshExcitation", "ExcitationQuadrature", "excitation_quadrature", "quadrature_for",
           "apply_quadrature", "build_excitation", "excitation_tables", "mesh_excitation",
           "draw_excitations", "force_over_hunting_period", "per_slice_error_map", "ErrorMap",
           "paper_slices", "table_for", "DeviationQuadrature", "deviation_quadrature",
           "deviation_quadrature_for", "deviation_excitation", "profile_weights", "LOOKUPS",
           "apply_deviations", "default_n_lead", "train_excitations"]
