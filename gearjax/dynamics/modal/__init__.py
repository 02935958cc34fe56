"""The modal solver (`_solver`; being split into modules of one idea, issue 38)."""
from ._solver import *  # noqa: F401,F403
from ._solver import __all__, _build_plan, _gamma, excitation_has_jumps  # noqa: F401
