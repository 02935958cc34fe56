"""`ExcitationQuadrature`: the draw-independent quadrature of the analytic (Eq. 14) draws,
its application to a draw, and the helpers the routes share (the lam_lead grid's
weights, the helix slope term, the static geometry, the jitted k'(lam) table)."""
from __future__ import annotations

import typing
from typing import Optional

import equinox as eqx
import jax
import jax.numpy as jnp

from ... import _checks
from ..deviations import ProfileErrors, _geometry_numbers, profile_coordinates
from ..geometry import GearPair, GearPairConfig
from ..stiffness import GMSOptions, StiffnessTable, default_n_pairs, paper_slices, stiffness_table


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
