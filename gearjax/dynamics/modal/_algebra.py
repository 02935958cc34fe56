"""The per-mode 2 x 2 algebra of the modal solver. A mode's 2 x 2 matrix is a tuple (qq, qp,
pq, pp) of (n,) arrays, a vector a tuple (q, p): products, the force column of a block
function (`gearjax.dynamics.etdrk4`), and the exact responses Gamma_0, Gamma_1 to a unit
step and a unit ramp (Hochbruck & Ostermann 2010, Acta Numerica 19, Eq. 2.9).
"""
from __future__ import annotations

from ..etdrk4 import _block_fn


def _mv(A, v):
    return (A[0] * v[0] + A[1] * v[1], A[2] * v[0] + A[3] * v[1])


def _force_col(A):
    """The force column (qp, pp) of a block function: its action on [0; 1]."""
    return (A[1], A[3])


def _gamma(w, c, tau, order: int = 0):
    """Exact response at the end of an interval of length tau to a force that starts at
    its beginning: a unit step (order 0: Gamma_0 = tau phi_1(B tau) [0; 1]) or a unit
    ramp (order 1: Gamma_1 = tau^2 phi_2(B tau) [0; 1]), per mode as (q, p); the
    variation-of-constants integrals of (s - sigma)_+^order (Hochbruck & Ostermann 2010,
    Eq. 2.9). w, c broadcast against tau."""
    f = _block_fn(w, c, tau, order + 1)
    scale = tau ** (order + 1)
    return (scale * f[1], scale * f[3])
