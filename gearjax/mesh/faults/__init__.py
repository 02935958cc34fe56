"""Tooth faults (`_specs`; being split into modules of one idea, issue 38)."""
from ._specs import *  # noqa: F401,F403
from ._specs import (__all__, WHEELS, _lam_at, _wheel_geometry, healthy_cells, n_slices_for,  # noqa: F401
                     single_pair_stiffness, stiffness_table)
