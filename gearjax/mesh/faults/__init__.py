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

The package's modules, one idea each: `_specs` (the fault configs, the spec language,
validation, the period), `_cuts` (a faulted tooth's profile grid, cuts and crossings),
`_sections` (the faulted strips' sections and a pair's stiffness over them), `_gms` (the
faulty GMS), `_group` (the group's through-face and wide-beam conventions), `_maps` (the
faulted slices' maps), `_force` (the faults' displacement force).
"""
from ..stiffness import n_slices_for, single_pair_stiffness, stiffness_table  # noqa: F401 (tests read them here)
from ._cuts import _lam_at, _wheel_geometry  # noqa: F401
from ._force import FaultForce, fault_force
from ._gms import FaultyGMS, faulty_gms, faulty_gms_at, healthy_cells
from ._group import bgu_line_of_action, through_bgu_displacement
from ._maps import FaultSliceMap, fault_slice_maps
from ._sections import FaultTables, fault_tables
from ._specs import (FAULT_TYPES, WHEELS, FaceFault, MissingTooth, RootCrack, ToothBreakage, ToothDestruction,
                     check_faults, fault_label, fault_period, fault_spec, parse_fault, with_sizes)

__all__ = ["MissingTooth", "ToothBreakage", "FaceFault", "ToothDestruction", "RootCrack", "FAULT_TYPES",
           "parse_fault", "fault_spec", "check_faults", "fault_period", "FaultyGMS", "faulty_gms",
           "faulty_gms_at", "FaultTables", "fault_tables", "FaultForce", "fault_force", "fault_label", "with_sizes",
           "FaultSliceMap", "fault_slice_maps", "through_bgu_displacement", "bgu_line_of_action"]
