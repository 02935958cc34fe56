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
"""
from __future__ import annotations

import functools
import math
import typing
from typing import NamedTuple, Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ... import _checks
from ..._cache import BoundedCache
from ..._interp import wrap_int
from ..deviations import (PROFILE_COORDINATES, DeviationConventions, ProfileErrors, ProfileErrorSpec, ToothDeviations,
                         _geometry_numbers, draw_with_args, e_wheel, profile_coordinates,
                         profile_draw_args, row_coordinates, row_positions)
from ..excitation_base import LOOKUPS, AbstractExcitation, period_grid
from ..geometry import GearPair, GearPairConfig
from ..stiffness import GMSOptions, StiffnessTable, default_n_pairs, paper_slices, stiffness_table

__all__ = ["MeshExcitation", "ExcitationQuadrature", "excitation_quadrature", "quadrature_for",
           "apply_quadrature", "build_excitation", "excitation_tables", "mesh_excitation",
           "draw_excitations", "force_over_hunting_period", "per_slice_error_map", "ErrorMap",
           "paper_slices", "table_for", "DeviationQuadrature", "deviation_quadrature",
           "deviation_quadrature_for", "deviation_excitation", "profile_weights", "LOOKUPS",
           "apply_deviations", "default_n_lead", "train_excitations"]

@typing.final
class MeshExcitation(AbstractExcitation):
    """Per-tooth excitation curves of a draw (pytree; vmappable over draws).

    P: (z_p, n) [N], pinion tooth i's force on the lam_lead grid linspace(0, lam_max, n);
    G: (z_g, n) [N], gear tooth j's; lam_max = 1 + eps_beta / eps_alpha; eps_alpha: the
    transverse contact ratio; n_pairs: pairs checked per instant (static); lookup (static):
    the phase `OdeModel` evaluates the force at, "mesh" (that of the mesh stiffness) or
    "nominal" (the nominal input-shaft angle, as the group's model).
    """

    P: jax.Array
    G: jax.Array
    lam_max: jax.Array
    eps_alpha: jax.Array
    n_pairs: int = eqx.field(static=True)
    lookup: str = eqx.field(static=True, default="mesh")

    @property
    def z_p(self) -> int:
        return self.P.shape[-2]

    @property
    def z_g(self) -> int:
        return self.G.shape[-2]

    @property
    def hunting_period(self) -> int:
        """lcm(z_p, z_g) [mesh periods]."""
        return math.lcm(self.z_p, self.z_g)

    @property
    def pair_curves(self) -> bool:
        """True: the force is the sum of the engaged pairs' per-tooth curves P and G."""
        return True

    def scaled(self, s):
        """The same excitation with its force tables multiplied by s (scalar, or one
        factor per draw of a batch: shape (B,)); the geometry fields are untouched."""
        s = jnp.asarray(s, jnp.float64)
        s = s.reshape(s.shape + (1, 1)) if s.ndim else s
        return eqx.tree_at(lambda e: (e.P, e.G), self, (self.P * s, self.G * s))

    def force(self, tau):
        """Total excitation force [N] at mesh phase(s) tau [mesh periods] (any real array)."""
        return _force(self, jnp.asarray(tau, jnp.float64))


@eqx.filter_jit
def _force(exc: MeshExcitation, tau):
    j = jnp.arange(exc.n_pairs, dtype=jnp.float64)
    m = jnp.floor(tau)[..., None] - j                       # engagement mesh count of each pair
    lam = (tau[..., None] - m) / exc.eps_alpha
    ip = wrap_int(m, exc.z_p)                               # pinion / gear tooth in that pair
    ig = wrap_int(m, exc.z_g)
    n = exc.P.shape[-1]
    u = lam / exc.lam_max * (n - 1)
    i0 = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, n - 2)
    t = jnp.clip(u - i0, 0.0, 1.0)
    val = (exc.P[ip, i0] * (1.0 - t) + exc.P[ip, i0 + 1] * t
           + exc.G[ig, i0] * (1.0 - t) + exc.G[ig, i0 + 1] * t)
    inside = (lam >= 0.0) & (lam <= exc.lam_max)
    return jnp.sum(jnp.where(inside, val, 0.0), -1)


def _lag(pair: GearPair):
    return pair.eps_beta / pair.eps_alpha


def _hat(ds, n_profile: int):
    """Linear-interpolation weights (ds.shape + (n_profile,)) of the random-term grid
    linspace(0, 1, n_profile) at ds (the interpolation of `errors.e_wheel`)."""
    u = jnp.clip(ds, 0.0, 1.0) * (n_profile - 1)
    return jnp.maximum(0.0, 1.0 - jnp.abs(u[..., None] - jnp.arange(n_profile)))


def _running_weights(lam, n: int):
    """Weights (lam.shape + (n,)) such that weights @ g is the exact integral from 0 to
    lam of the piecewise-linear interpolant of g on linspace(0, 1, n) (lam clipped)."""
    h = 1.0 / (n - 1)
    lam = jnp.clip(lam, 0.0, 1.0)[..., None]
    i = jnp.clip(jnp.floor(lam / h), 0, n - 2)
    d = lam - i * h
    q = jnp.arange(n, dtype=jnp.float64)
    # trapezoid sum to node i: h sum_{q<=i} g_q - h/2 (g_0 + g_i), then the partial cell
    w = h * (q <= i) - 0.5 * h * (q == 0) - 0.5 * h * (q == i)
    w = w + (q == i) * (d - d**2 / (2.0 * h)) + (q == i + 1) * d**2 / (2.0 * h)
    return w


@typing.final
class ExcitationQuadrature(eqx.Module):
    """Precomputed, draw-independent part of the excitation tables of one geometry.

    P_i(lam_lead_j) = sum_q Q[j, q] e_i(ds_q) is linear in Eq. 14's three terms:
    f_Ha_i * lin[j] + (f_f_i / 2) * sum_q Q[j, q] sin(2 pi n_i ds_q + phi_i) + (R_i @ H)[j].
    kind "nodes" (smooth and spur): nodes ds (n_q,) shared by all rows, Qt = Q^T (n_q, n_lead);
    kind "slices" (paper, helical): ds (n_lead, n_slices) per row, Qt = k_n (n_lead, n_slices).
    Arrays per wheel are stacked (pinion, gear) on the leading axis.
    """

    ds: jax.Array          # (2, n_q) or (2, n_lead, n_slices)
    Qt: jax.Array          # (n_q, n_lead) or (n_lead, n_slices)
    lin: jax.Array         # (2, n_lead) [N/m]
    H: jax.Array           # (2, n_profile, n_lead) [N/m]
    hb: jax.Array          # (n_lead,) [N/m]: sum_n k_n (zeta_n - 1/2), the helix slope term
    lam_max: jax.Array
    eps_alpha: jax.Array
    n_pairs: int = eqx.field(static=True)
    kind: str = eqx.field(static=True)

    @property
    def n_profile(self) -> int:
        return self.H.shape[-2]


def excitation_quadrature(pair: GearPair, table: StiffnessTable, options: GMSOptions = GMSOptions(),
                          n_slices: Optional[int] = None, n_lead: int = 256, n_fine: Optional[int] = None,
                          n_profile: int = 100, n_pairs: int = 4, spur: Optional[bool] = None,
                          n_sine: Optional[int] = None) -> ExcitationQuadrature:
    """Quadrature of the excitation tables (pure jnp; sizes and `spur` static).

    smooth: (W / r) int_lo^hi k'(lam) e(lam) dlam, exact for the piecewise-linear
    interpolant of k' e on linspace(0, 1, n_fine) (default 8 (n_table - 1) + 1, a
    refinement of the table grid: e = const reproduces `single_pair_stiffness`) for the
    linear and random terms (precomputed), and on linspace(0, 1, n_sine) (default
    2 (n_table - 1) + 1) for the sine term, the only one evaluated per draw.
    paper: the Table-1 slices (`paper_slices`). spur (r = 0): every slice at lam_lead,
    k_pair = W k'(lam_lead) (paper: floor(W / ws) ws k').
    """
    if spur is None:
        try:
            spur = float(pair.beta) == 0.0
        except (jax.errors.ConcretizationTypeError, TypeError):
            raise ValueError("spur must be given (True/False) when the geometry is traced") from None
    W = pair.width
    r = _lag(pair)
    r_safe = jnp.where(r < 1e-12, 1.0, r)
    lam_lead = jnp.linspace(0.0, 1.0, n_lead) * (1.0 + r)
    common = dict(lam_max=1.0 + r, eps_alpha=pair.eps_alpha, n_pairs=n_pairs)
    if options.mode == "paper" and n_slices is None:
        raise ValueError("n_slices is required in paper mode")

    def stack(f):
        return jnp.stack([f(0), f(1)])

    if spur:
        inside = (lam_lead >= 0.0) & (lam_lead <= 1.0)
        k = jnp.where(inside, options.method.spur_width(pair) * table.value(lam_lead), 0.0)
        ds = jnp.stack(profile_coordinates(pair, jnp.clip(lam_lead, 0.0, 1.0), options.path))
        Qt = jnp.diag(k)
        kind = "nodes"
        hb = jnp.zeros(n_lead, jnp.float64)      # every slice at once: sum_n k_n (zeta_n - 1/2) = 0
    elif options.mode == "smooth":
        n_tab = table.k.shape[-1]
        lo = jnp.clip(lam_lead - r_safe, 0.0, 1.0)
        hi = jnp.clip(lam_lead, 0.0, 1.0)

        def quad_on(nq):
            lam_q = jnp.linspace(0.0, 1.0, nq)
            Q = (W / r_safe) * (_running_weights(hi, nq) - _running_weights(lo, nq)) * table.value(lam_q)
            return Q.T, jnp.stack(profile_coordinates(pair, lam_q, options.path))

        # linear and random terms: draw-independent, precomputed on the fine grid
        n_f = n_fine if n_fine is not None else 8 * (n_tab - 1) + 1
        Qt_f, ds_f = quad_on(n_f)
        lin = ds_f @ Qt_f
        H = stack(lambda w: _hat(ds_f[w], n_profile).T @ Qt_f)
        hb = _helix_smooth(Qt_f, n_f, lam_lead, r_safe)
        # sine term: evaluated per draw on its own (coarser) grid
        Qt, ds = quad_on(n_sine if n_sine is not None else 2 * (n_tab - 1) + 1)
        return ExcitationQuadrature(ds=ds, Qt=Qt, lin=lin, H=H, hb=hb, kind="nodes", **common)
    else:
        lam_n, k_n = paper_slices(pair, table, lam_lead, options, n_slices)
        ds = jnp.stack(profile_coordinates(pair, jnp.clip(lam_n, 0.0, 1.0), options.path))
        Qt = k_n
        lin = stack(lambda w: jnp.sum(k_n * ds[w], -1))
        hb = _helix_paper(k_n, pair, options, n_slices)
        u = ds * (n_profile - 1)
        i0 = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, n_profile - 2)
        t = u - i0
        rows = jnp.broadcast_to(jnp.arange(n_lead)[:, None], k_n.shape)

        def hmat(w):
            Hm = jnp.zeros((n_lead, n_profile), jnp.float64)
            Hm = Hm.at[rows, i0[w]].add(k_n * (1.0 - t[w])).at[rows, i0[w] + 1].add(k_n * t[w])
            return Hm.T

        return ExcitationQuadrature(ds=ds, Qt=Qt, lin=lin, H=stack(hmat), hb=hb, kind="slices", **common)
    lin = ds @ Qt
    H = stack(lambda w: _hat(ds[w], n_profile).T @ Qt)
    return ExcitationQuadrature(ds=ds, Qt=Qt, lin=lin, H=H, hb=hb, kind=kind, **common)


def _helix_smooth(Qt_f, n_f: int, lam_lead, r):
    """sum_n k_n (zeta_n - 1/2) in smooth mode: the slice at lam lies at axial fraction
    zeta = (lam_lead - lam) / r (measured from the face end that enters first)."""
    lam_q = jnp.linspace(0.0, 1.0, n_f)
    zeta = (lam_lead[None, :] - lam_q[:, None]) / r
    return jnp.sum(Qt_f * (zeta - 0.5), 0)


def _helix_paper(k_n, pair, options, n_slices: int):
    """The same with the Table-1 slices: slice n (1-based) at zeta_n = n W_slice / W, where
    `paper_slices` evaluates its profile position."""
    zeta = jnp.arange(1, n_slices + 1, dtype=jnp.float64) * options.slice_width_um * 1e-6 / pair.width
    return jnp.sum(k_n * (zeta - 0.5), -1)


def apply_quadrature(quad: ExcitationQuadrature, errors: ProfileErrors):
    """Per-tooth force curves (P (z_p, n_lead), G (z_g, n_lead)) [N] of a draw."""
    out = []
    for w, we in enumerate((errors.pinion, errors.gear)):
        if we.random.shape[-1] != quad.n_profile:
            raise ValueError(f"errors.n_profile = {we.random.shape[-1]} does not match the "
                             f"quadrature's {quad.n_profile}")
        ds = quad.ds[w]
        if quad.kind == "nodes":
            sine = jnp.sin(2.0 * jnp.pi * we.n[:, None] * ds[None, :] + we.phase[:, None]) @ quad.Qt
        else:
            def one(np_):
                n_i, ph = np_
                return jnp.sum(quad.Qt * jnp.sin(2.0 * jnp.pi * n_i * ds + ph), -1)

            sine = jax.lax.map(one, (we.n, we.phase))
        out.append(errors.scale_f_Ha * we.f_Ha[:, None] * quad.lin[w][None, :]
                   + errors.scale_f_f * 0.5 * we.f_f[:, None] * sine
                   + errors.scale_random * (we.random @ quad.H[w])
                   + we.f_Hbeta[:, None] * quad.hb[None, :])
    return out[0], out[1]


def excitation_tables(pair: GearPair, table: StiffnessTable, errors: ProfileErrors,
                      options: GMSOptions = GMSOptions(), n_slices: Optional[int] = None,
                      n_lead: int = 256, n_fine: Optional[int] = None, spur: Optional[bool] = None,
                      n_sine: Optional[int] = None):
    """Per-tooth force curves (P (z_p, n_lead), G (z_g, n_lead)) [N] on the lam_lead grid
    linspace(0, 1 + r, n_lead) (pure jnp; jit/vmap/grad friendly, sizes static)."""
    quad = excitation_quadrature(pair, table, options, n_slices, n_lead, n_fine,
                                 errors.pinion.random.shape[-1], 1, spur, n_sine)
    return apply_quadrature(quad, errors)


def _static_geometry(geometry, options: GMSOptions):
    """(GearPair, n_pairs, n_slices, spur) for a config or a concrete GearPair."""
    if isinstance(geometry, GearPairConfig):
        options.check_against(geometry)
        pair = geometry.to_runtime()
        width_mm = geometry.face_width_mm
        spur = geometry.helix_angle_deg == 0.0
    elif isinstance(geometry, GearPair):
        pair = geometry
        _geometry_numbers(geometry)                 # concreteness check
        width_mm = float(pair.width) * 1e3
        spur = float(pair.beta) == 0.0
    else:
        raise ValueError(f"geometry must be a GearPairConfig or GearPair, got {type(geometry).__name__}")
    n_pairs = default_n_pairs(float(pair.eps_gamma)) + 1
    return pair, n_pairs, options.method.n_slices(width_mm), spur


def _table_options(options: GMSOptions) -> GMSOptions:
    """The options the k'(lam) table depends on (so paper/smooth share one compile)."""
    return GMSOptions(n_table=options.n_table, path=options.path, load_angle=options.load_angle)


@eqx.filter_jit
def _table_jit(pair, topts):
    return stiffness_table(pair, topts)


def table_for(pair: GearPair, options: GMSOptions = GMSOptions()) -> StiffnessTable:
    """`stiffness.stiffness_table`, jitted (compiled once per table options)."""
    return _table_jit(pair, _table_options(options))


def _check_size(name, v, lo, hi, optional=False):
    if isinstance(v, float):
        raise ValueError(f"{name} must be an integer, got {v!r}")
    _checks.integer(name, v, lo, hi, optional=optional)


_quad_jit = eqx.filter_jit(excitation_quadrature)


def quadrature_for(geometry, options: GMSOptions = GMSOptions(), *, table: Optional[StiffnessTable] = None,
                   n_lead: Optional[int] = None, n_fine: Optional[int] = None, n_profile: int = 100,
                   n_sine: Optional[int] = None, conventions: Optional[DeviationConventions] = None):
    """The draw-independent quadrature of a geometry (compute once, reuse for every draw).
    geometry: `GearPairConfig` (validated against options) or concrete `GearPair`.

    conventions: `DeviationConventions` of the draws (default physical): with the
    analytic ones (roll grid, linear) an `ExcitationQuadrature`, otherwise a
    `DeviationQuadrature` on the conventions' grid with n_profile rows. n_lead: lam_lead
    points (default 256, or `default_n_lead(n_profile)` for rows)."""
    _check_size("n_lead", n_lead, 8, 1_000_000, optional=True)
    _check_size("n_fine", n_fine, 8, 100_000, optional=True)
    _check_size("n_sine", n_sine, 8, 100_000, optional=True)
    _check_size("n_profile", n_profile, 2, 100_000)
    conventions = _conventions(conventions)
    if not conventions.analytic:
        return deviation_quadrature_for(geometry, options, n_profile, conventions.grid, conventions.interpolation,
                                        table=table, n_lead=n_lead, n_fine=n_fine)
    n_lead = 256 if n_lead is None else n_lead
    pair, n_pairs, n_slices, spur = _static_geometry(geometry, options)
    if table is None:
        table = table_for(pair, options)
    return _quad_jit(pair, table, options, n_slices, n_lead, n_fine, n_profile, n_pairs, spur, n_sine)


def _conventions(conventions) -> DeviationConventions:
    if conventions is None:
        return DeviationConventions()
    if not isinstance(conventions, DeviationConventions):
        raise ValueError(f"conventions must be a DeviationConventions, got {type(conventions).__name__}")
    return conventions


# ---------------------------------------------------------------- explicit deviations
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


@eqx.filter_jit
def build_excitation(quad, errors, lookup: str = "mesh") -> MeshExcitation:
    """`MeshExcitation` of one draw (jitted; vmappable over errors): an
    `ExcitationQuadrature` with `ProfileErrors`, or a `DeviationQuadrature` with
    `ProfileErrors` or `ToothDeviations`. lookup: "mesh" or "nominal" (module doc)."""
    if lookup not in LOOKUPS:
        raise ValueError(f"lookup = {lookup!r} is not one of: {', '.join(LOOKUPS)}")
    if isinstance(quad, DeviationQuadrature):
        P, G = apply_deviations(quad, errors)
    else:
        if not isinstance(errors, ProfileErrors):
            raise ValueError(f"an ExcitationQuadrature takes ProfileErrors, got {type(errors).__name__}; "
                             f"use deviation_excitation for ToothDeviations")
        P, G = apply_quadrature(quad, errors)
    return MeshExcitation(P=P, G=G, lam_max=quad.lam_max, eps_alpha=quad.eps_alpha, n_pairs=quad.n_pairs,
                          lookup=lookup)


def deviation_excitation(geometry, deviations: ToothDeviations, options: GMSOptions = GMSOptions(),
                         conventions: Optional[DeviationConventions] = None, *,
                         table: Optional[StiffnessTable] = None, n_lead: Optional[int] = None,
                         n_fine: Optional[int] = None) -> MeshExcitation:
    """`MeshExcitation` of explicit per-tooth deviations (measured, or a reference replay).

    deviations: `ToothDeviations` (`tooth_deviations`, `load_deviations`); batched
    (leading axis B) gives a batched excitation, ready for
    `Simulator.simulate(speed, load, draws=B, excitations=(exc,))` (one per stage).
    conventions: their `interpolation` and `excitation_phase` apply (the rows' own
    coordinate replaces `grid`); default physical; `deviation_conventions_for(preset)`
    for a preset's. n_lead: points of the lam_lead tables (default `default_n_lead`).
    Validated before any computation (tooth counts against the geometry).
    """
    if not isinstance(deviations, ToothDeviations):
        raise ValueError(f"deviations must be ToothDeviations (tooth_deviations / load_deviations), "
                         f"got {type(deviations).__name__}")
    conventions = _conventions(conventions)
    z_p, z_g, *_ = _geometry_numbers(geometry.to_runtime() if isinstance(geometry, GearPairConfig) else geometry)
    if (deviations.z_p, deviations.z_g) != (z_p, z_g):
        raise ValueError(f"deviations have {deviations.z_p}/{deviations.z_g} teeth (columns); the geometry has "
                         f"{z_p}/{z_g}")
    if len(deviations.batch_shape) > 1:
        raise ValueError(f"deviations: at most one batch axis, got batch shape {deviations.batch_shape}")
    dq = deviation_quadrature_for(geometry, options, deviations.n_points, deviations.coordinate,
                                  conventions.interpolation, table=table, n_lead=n_lead, n_fine=n_fine)
    lookup = conventions.excitation_phase
    if deviations.batch_shape:
        return _dev_batch(dq, deviations, lookup)
    return build_excitation(dq, deviations, lookup)


@eqx.filter_jit
def _dev_batch(dq, deviations, lookup):
    return jax.vmap(lambda d: build_excitation(dq, d, lookup))(deviations)


def train_excitations(train, deviations: ToothDeviations, conventions: Optional[DeviationConventions] = None,
                      stage: int = 0) -> tuple:
    """The `excitations` argument of `Simulator.simulate` / `run_batch` for explicit
    deviations on one stage of a train: a tuple with one entry per stage, the given stage's
    batched `MeshExcitation` (leading axis B = the deviations' batch, 1 if unbatched), None
    (ideal) for the others. `Simulator.simulate(speed, load, draws=B, excitations=...)`."""
    stages = getattr(train, "stages", None)
    if stages is None:
        raise ValueError(f"train must be a TrainConfig, got {type(train).__name__}")
    _checks.integer("stage", stage, 0, len(stages) - 1)
    st = stages[stage]
    exc = deviation_excitation(st.geometry, deviations, st.gms, conventions)
    if not deviations.batch_shape:
        exc = jax.tree_util.tree_map(lambda v: v[None], exc)
    return tuple(exc if j == stage else None for j in range(len(stages)))


def mesh_excitation(geometry, errors: ProfileErrors, options: GMSOptions = GMSOptions(), *,
                    table: Optional[StiffnessTable] = None, n_lead: Optional[int] = None,
                    n_fine: Optional[int] = None, n_sine: Optional[int] = None,
                    conventions: Optional[DeviationConventions] = None) -> MeshExcitation:
    """`MeshExcitation` of one draw of errors (quadrature + build; for many draws of one
    geometry call `quadrature_for` once and `build_excitation` per draw).

    table: precomputed k'(lam) table (default: computed for options).
    n_lead: points of the lam_lead grid over [0, 1 + r] (default as `quadrature_for`); n_fine: points of the fine
    quadrature grid over [0, 1] of smooth mode (default 8 (n_table - 1) + 1); n_sine: that
    of the sine term (default 2 (n_table - 1) + 1); conventions: `DeviationConventions`
    (default physical).
    """
    conventions = _conventions(conventions)
    quad = quadrature_for(geometry, options, table=table, n_lead=n_lead, n_fine=n_fine,
                          n_profile=errors.pinion.random.shape[-1], n_sine=n_sine, conventions=conventions)
    return build_excitation(quad, errors, conventions.excitation_phase)


@eqx.filter_jit
def _batch(keys, args, spec, quad, lookup):
    # args: `profile_draw_args` (hashable numbers, not the GearPairConfig: geometries of
    # the same tolerance classes and quadrature sizes share one compile)
    def one(k):
        return build_excitation(quad, draw_with_args(k, args, spec), lookup)

    return jax.vmap(one)(keys)


def draw_excitations(keys, geometry: GearPairConfig, spec: ProfileErrorSpec = ProfileErrorSpec(),
                     options: GMSOptions = GMSOptions(), *, quad=None,
                     n_lead: Optional[int] = None, n_fine: Optional[int] = None,
                     n_sine: Optional[int] = None) -> MeshExcitation:
    """Draw errors and tabulate excitations for a batch of keys (shape (B,) typed keys or
    (B, 2) uint32): a batched `MeshExcitation` (leading axis B; jax.vmap its .force).

    The draws follow `spec.conventions`: with the analytic (physical) ones the given
    `ExcitationQuadrature` is used; otherwise each draw is sampled at the rows of the
    conventions' grid (as the group's model builds its matrices) and a cached
    `DeviationQuadrature` replaces a `quad` that does not fit. n_lead: default 256
    (analytic) or `default_n_lead(spec.n_profile)` (rows)."""
    if not isinstance(geometry, GearPairConfig):
        raise ValueError(f"geometry must be a GearPairConfig, got {type(geometry).__name__}")
    if not isinstance(spec, ProfileErrorSpec):
        raise ValueError(f"spec must be a ProfileErrorSpec, got {type(spec).__name__}")
    conv = _conventions(spec.conventions)
    if conv.analytic:
        if not isinstance(quad, ExcitationQuadrature):
            quad = quadrature_for(geometry, options, n_lead=n_lead, n_fine=n_fine, n_profile=spec.n_profile,
                                  n_sine=n_sine)
    elif not (isinstance(quad, DeviationQuadrature) and quad.coordinate == conv.grid
              and quad.interpolation == conv.interpolation and quad.n_points == spec.n_profile):
        quad = deviation_quadrature_for(geometry, options, spec.n_profile, conv.grid, conv.interpolation,
                                        n_lead=n_lead, n_fine=n_fine)
    return _batch(keys, profile_draw_args(geometry, spec), spec, quad, conv.excitation_phase)


def force_over_hunting_period(exc: AbstractExcitation, n_per_mesh: int = 64):
    """(tau, force): the excitation [N] at tau = k / n_per_mesh over one hunting period
    lcm(z_p, z_g) meshes (a power-of-two n_per_mesh makes tau + period exact)."""
    if isinstance(n_per_mesh, bool) or not isinstance(n_per_mesh, int) or not 1 <= n_per_mesh <= 100_000:
        raise ValueError(f"n_per_mesh = {n_per_mesh!r} is outside its valid range [1, 100000]")
    tau = period_grid(exc.hunting_period, n_per_mesh)
    return tau, exc.force(tau)


class ErrorMap(NamedTuple):
    """Per-slice profile errors over one pass of a pair through the mesh (Fig. 10).

    lam_lead: (n_lead,) leading-slice position; mesh_periods: lam_lead * eps_alpha;
    z_mm: (n_slices,) axial slice centres from the leading face end [mm];
    e_pinion, e_gear: (n_lead, n_slices) [m], NaN where the slice is out of contact.
    """

    lam_lead: jax.Array
    mesh_periods: jax.Array
    z_mm: jax.Array
    e_pinion: jax.Array
    e_gear: jax.Array


def per_slice_error_map(geometry, errors: ProfileErrors, options: GMSOptions = GMSOptions(),
                        tooth_p: int = 0, tooth_g: int = 0, n_lead: int = 200,
                        n_slices: int = 60) -> ErrorMap:
    """Errors of pinion tooth `tooth_p` and gear tooth `tooth_g` at each slice (slice at
    axial fraction zeta sits at lam = lam_lead - zeta r) while the pair passes the mesh."""
    _check_size("n_lead", n_lead, 2, 1_000_000)
    _check_size("n_slices", n_slices, 1, 100_000)
    pair, _, _, _ = _static_geometry(geometry, options)
    for name, t, z in (("tooth_p", tooth_p, errors.pinion.z), ("tooth_g", tooth_g, errors.gear.z)):
        if isinstance(t, bool) or not isinstance(t, int) or not 0 <= t < z:
            raise ValueError(f"{name} = {t!r} is outside its valid range [0, {z - 1}]")
    return _error_map(pair, errors, options.path, tooth_p, tooth_g, n_lead, n_slices)


@eqx.filter_jit
def _error_map(pair, errors, path, tooth_p, tooth_g, n_lead, n_slices):
    r = _lag(pair)
    lam_lead = jnp.linspace(0.0, 1.0, n_lead) * (1.0 + r)
    zeta = (jnp.arange(n_slices) + 0.5) / n_slices
    lam = lam_lead[:, None] - zeta[None, :] * r
    inside = (lam >= 0.0) & (lam <= 1.0)
    ds_p, ds_g = profile_coordinates(pair, jnp.clip(lam, 0.0, 1.0), path)
    e_p = jnp.where(inside, e_wheel(errors, "pinion", tooth_p, ds_p), jnp.nan)
    e_g = jnp.where(inside, e_wheel(errors, "gear", tooth_g, ds_g), jnp.nan)
    return ErrorMap(lam_lead=lam_lead, mesh_periods=lam_lead * pair.eps_alpha,
                    z_mm=zeta * pair.width * 1e3, e_pinion=e_p, e_gear=e_g)
