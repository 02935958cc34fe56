"""`DeviationQuadrature`: the draw-independent weights that turn per-tooth deviation
matrices (rows along the profile, linear or not-a-knot spline between them) into the
excitation tables, and their application to `ToothDeviations` or a draw at its rows."""
from __future__ import annotations

import functools
import typing
from typing import Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ... import _checks
from ..._cache import BoundedCache
from ..deviations import PROFILE_COORDINATES, ProfileErrors, ToothDeviations, row_coordinates, row_positions
from ..geometry import GearPair, GearPairConfig
from ..stiffness import GMSOptions, StiffnessTable, paper_slices
from ._quadrature import _check_size, _helix_paper, _helix_smooth, _lag, _running_weights, _static_geometry, table_for


@functools.lru_cache(maxsize=64)
def _spline_curvature_matrix(n: int) -> np.ndarray:
    """(n, n): the second derivatives at the knots x_k = k / (n - 1) of the not-a-knot
    cubic spline through values y are M @ y (de Boor, "A Practical Guide to Splines",
    1978; the end condition of MATLAB/Octave `spline` with as many values as sites,
    which the group's model uses). Built once per n from scipy's CubicSpline of the
    identity (the spline is linear in y)."""
    from scipy.interpolate import CubicSpline

    x = np.linspace(0.0, 1.0, n)            # (n = 2: the line; n = 3: the parabola)
    return np.asarray(CubicSpline(x, np.eye(n), axis=0, bc_type="not-a-knot")(x, 2))


def profile_weights(u, n_points: int, interpolation: str = "linear"):
    """Weights (u.shape + (n_points,)) that interpolate values at the rows x_k = k /
    (n_points - 1) to the positions u in [0, 1] (clipped): piecewise linear, or the
    not-a-knot cubic spline (exact: S(u) = linear part + h^2/6 [((1-t)^3 - (1-t)) M_i +
    (t^3 - t) M_i+1], M the knots' second derivatives)."""
    _checks.choice("interpolation", interpolation, ("linear", "spline"))
    u = jnp.clip(jnp.asarray(u, jnp.float64), 0.0, 1.0)
    h = 1.0 / (n_points - 1)
    i = jnp.clip(jnp.floor(u / h).astype(jnp.int32), 0, n_points - 2)
    t = u / h - i
    e0 = jax.nn.one_hot(i, n_points, dtype=jnp.float64)
    e1 = jax.nn.one_hot(i + 1, n_points, dtype=jnp.float64)
    a, b = (1.0 - t)[..., None], t[..., None]
    w = a * e0 + b * e1
    if interpolation == "spline":
        M = jnp.asarray(_spline_curvature_matrix(n_points))
        c = (h * h / 6.0) * ((a**3 - a) * e0 + (b**3 - b) * e1)
        w = w + c @ M
    return w


@typing.final
class DeviationQuadrature(eqx.Module):
    """Draw-independent weights that turn per-tooth deviation matrices into the excitation
    tables of one geometry: P_i = D_pinion[:, i] @ R[0] + f_Hbeta_i hb, G_j likewise.

    R: (2, n_points, n_lead) [N/m], the stiffness-weighted interpolation from the rows to
    the slices in contact; row_ds: (2, n_points) the normalised roll coordinate of each
    row (where a draw samples Eq. 14); hb: (n_lead,) [N/m] the helix slope weights;
    coordinate, interpolation (static): those of the rows.
    """

    R: jax.Array
    row_ds: jax.Array
    hb: jax.Array
    lam_max: jax.Array
    eps_alpha: jax.Array
    n_pairs: int = eqx.field(static=True)
    coordinate: str = eqx.field(static=True)
    interpolation: str = eqx.field(static=True)

    @property
    def n_points(self) -> int:
        return self.R.shape[-2]


def deviation_quadrature(pair: GearPair, table: StiffnessTable, options: GMSOptions = GMSOptions(),
                         n_slices: Optional[int] = None, n_lead: int = 256, n_fine: Optional[int] = None,
                         n_points: int = 100, n_pairs: int = 4, spur: Optional[bool] = None,
                         coordinate: str = "roll", interpolation: str = "linear") -> DeviationQuadrature:
    """`DeviationQuadrature` (pure jnp; sizes, coordinate, interpolation and `spur` static).

    spur: every slice at lam_lead, R[:, j] = W k'(lam_j) w(u(lam_j)); smooth helical:
    (W / r) int k'(lam) w(u(lam)) dlam over the loaded interval on linspace(0, 1, n_fine)
    (default 8 (n_table - 1) + 1); paper: the Table-1 slices. w: `profile_weights`,
    u: `deviations.row_positions` of the slice's contact on each wheel."""
    if spur is None:
        try:
            spur = float(pair.beta) == 0.0
        except (jax.errors.ConcretizationTypeError, TypeError):
            raise ValueError("spur must be given (True/False) when the geometry is traced") from None
    if options.mode == "paper" and n_slices is None:
        raise ValueError("n_slices is required in paper mode")
    W = pair.width
    r = _lag(pair)
    r_safe = jnp.where(r < 1e-12, 1.0, r)
    lam_lead = jnp.linspace(0.0, 1.0, n_lead) * (1.0 + r)
    row_ds = jnp.stack([row_coordinates(pair, w, n_points, coordinate) for w in ("pinion", "gear")])

    def weights(lam):                                   # (2,) + lam.shape + (n_points,)
        u = row_positions(pair, lam, coordinate, options.path)
        return [profile_weights(uw, n_points, interpolation) for uw in u]

    if spur:
        inside = (lam_lead >= 0.0) & (lam_lead <= 1.0)
        k = jnp.where(inside, options.method.spur_width(pair) * table.value(lam_lead), 0.0)
        R = jnp.stack([(B * k[:, None]).T for B in weights(jnp.clip(lam_lead, 0.0, 1.0))])
        hb = jnp.zeros(n_lead, jnp.float64)
    elif options.mode == "smooth":
        n_f = n_fine if n_fine is not None else 8 * (table.k.shape[-1] - 1) + 1
        lam_q = jnp.linspace(0.0, 1.0, n_f)
        lo = jnp.clip(lam_lead - r_safe, 0.0, 1.0)
        hi = jnp.clip(lam_lead, 0.0, 1.0)
        Qt = ((W / r_safe) * (_running_weights(hi, n_f) - _running_weights(lo, n_f)) * table.value(lam_q)).T
        R = jnp.stack([B.T @ Qt for B in weights(lam_q)])
        hb = _helix_smooth(Qt, n_f, lam_lead, r_safe)
    else:
        lam_n, k_n = paper_slices(pair, table, lam_lead, options, n_slices)
        u = row_positions(pair, jnp.clip(lam_n, 0.0, 1.0), coordinate, options.path)

        def one(args):                                  # one lam_lead row: (n_slices,) -> (n_points,)
            kr, ur = args
            return kr @ profile_weights(ur, n_points, interpolation)

        R = jnp.stack([jax.lax.map(one, (k_n, uw)).T for uw in u])
        hb = _helix_paper(k_n, pair, options, n_slices)
    return DeviationQuadrature(R=R, row_ds=row_ds, hb=hb, lam_max=1.0 + r, eps_alpha=pair.eps_alpha,
                               n_pairs=n_pairs, coordinate=coordinate, interpolation=interpolation)


_dev_quad_jit = eqx.filter_jit(deviation_quadrature)
_DEV_QUADS = BoundedCache(16)


def default_n_lead(n_points: int) -> int:
    """lam_lead points of a deviation table: 8 per row interval (at least 256), so that the
    spline between rows is resolved (the group's model evaluates it at every sample: about
    6 samples per row interval at 17 x 40 meshes/s and 258.4 kHz)."""
    return max(256, 8 * (n_points - 1) + 1)


def deviation_quadrature_for(geometry, options: GMSOptions = GMSOptions(), n_points: int = 100,
                             coordinate: str = "roll", interpolation: str = "linear", *,
                             table: Optional[StiffnessTable] = None, n_lead: Optional[int] = None,
                             n_fine: Optional[int] = None) -> DeviationQuadrature:
    """The `DeviationQuadrature` of a geometry for n_points rows in `coordinate` (validated;
    a small cache keyed by the configuration when geometry is a `GearPairConfig`).
    n_lead: default `default_n_lead(n_points)`."""
    _check_size("n_points", n_points, 2, 100_000)
    n_lead = default_n_lead(n_points) if n_lead is None else n_lead
    _check_size("n_lead", n_lead, 8, 1_000_000)
    _check_size("n_fine", n_fine, 8, 100_000, optional=True)
    _checks.choice("coordinate", coordinate, PROFILE_COORDINATES)
    _checks.choice("interpolation", interpolation, ("linear", "spline"))
    def make():
        pair, n_pairs, n_slices, spur = _static_geometry(geometry, options)
        tab = table_for(pair, options) if table is None else table
        return _dev_quad_jit(pair, tab, options, n_slices, n_lead, n_fine, n_points, n_pairs, spur, coordinate,
                             interpolation)

    if isinstance(geometry, GearPairConfig) and table is None:
        return _DEV_QUADS.get((geometry, options, n_points, coordinate, interpolation, n_lead, n_fine), make)
    return make()


def _rows_from_errors(dq: DeviationQuadrature, errors: ProfileErrors):
    """Eq. 14 of a draw at the quadrature's rows: (D_pinion (n, z_p), D_gear (n, z_g)),
    the random term's value k at row k (for "reference" rows the gear's are flipped, so
    its value k stays at radius row k)."""
    out = []
    for w, we in enumerate((errors.pinion, errors.gear)):
        if we.random.shape[-1] != dq.n_points:
            raise ValueError(f"errors.n_profile = {we.random.shape[-1]} does not match the "
                             f"quadrature's {dq.n_points} rows")
        ds = dq.row_ds[w]
        rnd = we.random[:, ::-1] if (dq.coordinate == "reference" and w == 1) else we.random
        e = (errors.scale_f_Ha * we.f_Ha[:, None] * ds[None, :]
             + errors.scale_f_f * 0.5 * we.f_f[:, None] * jnp.sin(2.0 * jnp.pi * we.n[:, None] * ds[None, :]
                                                                   + we.phase[:, None])
             + errors.scale_random * rnd)
        out.append(e.T)
    return out[0], out[1]


def apply_deviations(dq: DeviationQuadrature, deviations) -> tuple:
    """Per-tooth force curves (P (z_p, n_lead), G (z_g, n_lead)) [N] of one set of
    deviations (`ToothDeviations` in the quadrature's coordinate, or a `ProfileErrors`
    draw sampled at its rows)."""
    if isinstance(deviations, ProfileErrors):
        Dp, Dg = _rows_from_errors(dq, deviations)
        hp, hg = deviations.pinion.f_Hbeta, deviations.gear.f_Hbeta
    elif isinstance(deviations, ToothDeviations):
        if deviations.coordinate != dq.coordinate:
            raise ValueError(f"deviations.coordinate = {deviations.coordinate!r} does not match the "
                             f"quadrature's {dq.coordinate!r}")
        if deviations.n_points != dq.n_points:
            raise ValueError(f"deviations.n_points = {deviations.n_points} does not match the "
                             f"quadrature's {dq.n_points}")
        Dp, Dg = deviations.pinion, deviations.gear
        hp, hg = deviations.f_Hbeta_pinion, deviations.f_Hbeta_gear
    else:
        raise ValueError(f"deviations must be ToothDeviations or ProfileErrors, got {type(deviations).__name__}")
    P = Dp.T @ dq.R[0] + hp[:, None] * dq.hb[None, :]
    G = Dg.T @ dq.R[1] + hg[:, None] * dq.hb[None, :]
    return P, G
