"""Mesh excitation force of the profile errors (paper Sec. 2.6, Eq. 17): see `_quadrature`."""
from ._quadrature import *  # noqa: F401,F403
from ._quadrature import __all__  # noqa: F401
