"""Per-tooth profile deviations of both wheels (paper Sec. 2.6, Eqs. 14-17): see `_draws`."""
from ._draws import *  # noqa: F401,F403
from ._draws import __all__  # noqa: F401
from ._draws import _geometry_numbers, draw_with_args, profile_draw_args, row_positions  # noqa: F401
