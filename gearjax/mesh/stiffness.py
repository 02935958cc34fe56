"""Gear mesh stiffness (GMS) by the potential-energy method, multi-slice for helical gears.

Paper: Cohen et al. (2024), Secs. 2.2-2.5.

- A slice is a spur tooth pair. Its compliance (Eq. 6) is Hertz (Eq. 7) plus, for each
  wheel, bending (Eq. 8), shear (Eq. 9), axial compression (Eq. 10) and the fillet
  foundation (Eq. 11, Sainsot et al. 2004 with the paper's Table 6). Every term is
  inversely proportional to the slice width, so a slice is characterised by its
  stiffness per unit width k'(lam), a function of where the contact sits on the
  transverse path of contact, lam in [0, 1] (0 = initial contact point of the pinion,
  1 = pinion tip).
- Slices in contact follow Table 1 (Eqs. 3-5). The contact line on the base plane is
  inclined at the base helix angle beta_b, so the slice at axial distance z from the
  leading face end lags the leading slice by z tan(beta_b) along the path of contact.
  Eq. 3 in this reading is W_max = g_alpha / tan(beta_b) = W eps_alpha / eps_beta, which
  makes the growth/constant/shrinkage durations agree with the contact ratios used in
  Eq. 12 (a pair stays in mesh eps_gamma mesh periods).
- Total GMS (Eqs. 12-13): the single-pair curve shifted by whole mesh periods, summed
  over the pairs in contact.

Two integration modes share all of the above:
- "paper": the ceil-index slice masks of Table 1 with a slice width (15 um default);
- "smooth": the exact integral over the loaded interval of the (piecewise-linear)
  k'(lam), through its antiderivative: differentiable in helix angle and face width.
"""
from __future__ import annotations

import abc
import dataclasses
import math
import typing
from typing import ClassVar, Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _checks
from .geometry import GearPair, GearPairConfig
from .profile import fillet_nodes, flank_nodes, involute_point, relief, roll_at, tooth_profile

__all__ = ["GMSOptions", "GMSMethod", "SmoothGMS", "PaperGMS", "gms_method", "n_slices_for", "StiffnessTable", "slice_compliances", "stiffness_table", "load_moments", "load_moments_cycle",
           "single_pair_stiffness", "paper_slices", "mesh_stiffness", "mesh_stiffness_cells", "gms_table", "SAINSOT_TABLE6",
           "hertz_stiffness_per_width"]

# Paper Table 6 (Sainsot et al. 2004): X* = A/theta_f^2 + B h_f^2 + C h_f/theta_f + D/theta_f + E h_f + F
SAINSOT_TABLE6 = {
    "L": (-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045),
    "M": (60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086),
    "P": (-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236),
    "Q": (-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904),
}

_GL_X, _GL_W = np.polynomial.legendre.leggauss(32)


class GMSMethod(eqx.Module):
    """How the slices in contact are summed (a value passed in `GMSOptions(method=...)`)."""

    mode: ClassVar[str]

    @abc.abstractmethod
    def n_slices(self, width_mm: float) -> Optional[int]:
        """Static slice count for a face width [mm] (None: no slices)."""

    @abc.abstractmethod
    def helical_pair(self, pair: GearPair, table: "StiffnessTable", lam_lead, n_slices):
        """Single-pair stiffness [N/m] of a helical pair at leading-slice position lam_lead."""

    @abc.abstractmethod
    def spur_width(self, pair: GearPair):
        """Loaded width [m] of a spur pair (every slice at the same profile height)."""


@typing.final
class SmoothGMS(GMSMethod):
    """The exact integral of k'(lam) over the loaded width (differentiable in helix angle
    and face width): Eq. 5 with the slice width going to zero."""

    mode: ClassVar[str] = "smooth"

    def n_slices(self, width_mm: float) -> Optional[int]:
        return None

    def helical_pair(self, pair, table, lam_lead, n_slices):
        r = _lag(pair)
        lo = jnp.clip(lam_lead - r, 0.0, 1.0)
        hi = jnp.clip(lam_lead, 0.0, 1.0)
        return pair.width / r * (table.integral(hi) - table.integral(lo))

    def spur_width(self, pair):
        return pair.width


@typing.final
class PaperGMS(GMSMethod):
    """The paper's Table-1 ceil-index slice masks with slices of `slice_width_um` [um]
    (paper Sec. 3.2: under 1 % error from about 15 um on)."""

    mode: ClassVar[str] = "paper"
    slice_width_um: float = eqx.field(static=True, default=15.0)

    def __check_init__(self):
        _checks.number("slice_width_um", self.slice_width_um, 0.0, None, lo_open=True, unit="um")

    def n_slices(self, width_mm: float) -> int:
        """floor(W / W_slice)."""
        return int(math.floor(width_mm * 1e3 / self.slice_width_um + 1e-9))

    def helical_pair(self, pair, table, lam_lead, n_slices):
        return jnp.sum(paper_slices(pair, table, lam_lead, self, n_slices)[1], -1)

    def spur_width(self, pair):
        ws = self.slice_width_um * 1e-6
        return jnp.floor(pair.width / ws + 1e-9) * ws


# Slices of paper mode are allocated per evaluation point: bound their count.
MAX_SLICE_EVALUATIONS = 50_000_000


@typing.final
class GMSOptions(eqx.Module):
    """Options of the GMS computation (validated at construction).

    method: `SmoothGMS()` (default: exact integral over the loaded width) or
        `PaperGMS(slice_width_um=15)` (the paper's Table 1 masks).
    n_table: points of the k'(lam) table along the path of contact.
    path: how a contact position maps to the two contact radii: "line_of_action"
        (physical: uniform motion along the line of action) or "reference" (the
        group's spur model: the contact radius runs linearly in time on each wheel).
    load_angle: "local" (the force along the line of action, load angle at the contact
        point) or "pressure" (components at the constant pressure angle, as the
        group's spur model does).
    sampling: how the simulator's table over one mesh cycle samples the GMS: "cell" (value
        j the mean over the cell of phase j, `mesh_stiffness_cells`: contact boundaries
        move the table continuously, so it is smooth in the geometry; smooth mode only)
        or "point" (the GMS at the phase, as the group's model samples it; the paper
        mode's only choice). None (default): "cell" in smooth mode, "point" in paper mode.
    """

    method: GMSMethod = SmoothGMS()
    n_table: int = eqx.field(static=True, default=129)
    path: str = eqx.field(static=True, default="line_of_action")
    load_angle: str = eqx.field(static=True, default="local")
    sampling: Optional[str] = eqx.field(static=True, default=None)

    def __check_init__(self):
        if not isinstance(self.method, GMSMethod):
            raise ValueError(f"method must be SmoothGMS() or PaperGMS(slice_width_um=...), got {self.method!r}")
        _checks.integer("n_table", self.n_table, 8, 100_000)
        _checks.choice("path", self.path, ("line_of_action", "reference"))
        _checks.choice("load_angle", self.load_angle, ("local", "pressure"))
        if self.sampling is not None:
            _checks.choice("sampling", self.sampling, ("cell", "point"))
            if self.sampling == "cell" and self.method.mode != "smooth":
                raise ValueError("sampling = 'cell' needs method SmoothGMS() (the paper mode's slice masks are "
                                 "sampled at points); valid for PaperGMS: 'point'")

    def at_points(self) -> "GMSOptions":
        """These options with sampling "point" (a crowned mesh's loaded GMS is solved at the
        table's phases, so its unloaded table is sampled there too)."""
        return dataclasses.replace(self, sampling="point")

    @property
    def table_sampling(self) -> str:
        """The resolved sampling: "cell" or "point"."""
        if self.sampling is not None:
            return self.sampling
        return "cell" if self.method.mode == "smooth" else "point"

    @property
    def mode(self) -> str:
        """"smooth" or "paper" (the method's name)."""
        return self.method.mode

    @property
    def slice_width_um(self) -> Optional[float]:
        """Slice width of paper mode [um] (None in smooth mode)."""
        return getattr(self.method, "slice_width_um", None)

    def check_against(self, cfg: GearPairConfig) -> None:
        """Checks that need the geometry: slice width within (0, face width]."""
        sw = self.slice_width_um
        if sw is not None and not sw <= cfg.face_width_mm * 1e3:
            raise ValueError(f"slice_width_um = {_checks.fmt(sw)} is outside its valid range "
                             f"(0, {cfg.face_width_mm * 1e3:g}] um (the face width)")


def gms_method(mode: str = "smooth", slice_width_um: Optional[float] = None) -> GMSMethod:
    """The method value for a mode name (the command line's spelling)."""
    _checks.choice("mode", mode, ("smooth", "paper"))
    if mode == "smooth":
        if slice_width_um is not None:
            raise ValueError("slice_width_um applies to mode 'paper' only (smooth mode has no slices)")
        return SmoothGMS()
    return PaperGMS() if slice_width_um is None else PaperGMS(slice_width_um=slice_width_um)


def hertz_stiffness_per_width(pair: GearPair):
    """Eq. 7 per unit width: k_h / W = pi E / (4 (1 - nu^2)) [N/m per m]."""
    return jnp.pi * pair.E / (4.0 * (1.0 - pair.nu**2))


def _sainsot(name, h_f, theta_f):
    A, B, C, D, E, F = SAINSOT_TABLE6[name]
    return A / theta_f**2 + B * h_f**2 + C * h_f / theta_f + D / theta_f + E * h_f + F


def contact_radii(pair: GearPair, lam, path: str = "line_of_action"):
    """Contact radii (pinion, gear) [m] at path positions lam in [0, 1]."""
    p, g = pair.wheel("pinion"), pair.wheel("gear")
    s0, s1 = pair.roll_limits()
    L = pair.line_of_action_length
    if path == "line_of_action":
        s_p = s0 + lam * (s1 - s0)
        return jnp.sqrt(p.r_base**2 + s_p**2), jnp.sqrt(g.r_base**2 + (L - s_p)**2)
    r_p0 = jnp.sqrt(p.r_base**2 + s0**2)
    r_g0 = jnp.sqrt(g.r_base**2 + (L - s1)**2)
    return r_p0 + lam * (p.r_tip - r_p0), g.r_tip - lam * (g.r_tip - r_g0)


def slice_compliances(pair: GearPair, which: str, r_c, load_angle: str = "local", thickness=None, split=None,
                      width=None, angle=None, centroid=None):
    """Compliances per unit width [m/N * m] of one wheel's tooth loaded at radius r_c.

    Returns dict with bending (Eq. 8, M^2/(E I) with the force normal to the face
    width), shear (Eq. 9), axial (Eq. 10) and fillet foundation (Eq. 11). The integrals
    run along the tooth axis x from the root chord to the contact point, in the outline's
    own parameters, where the integrands are smooth (`gearjax.mesh.profile`): the fillet's
    arc angle, the involute's roll distance (y(x) has a square-root end at the root and a
    3/2-power one at the base circle, which no quadrature in x resolves), Gauss-Legendre
    panels split where the outline or the section has a kink: the base circle, the tip
    relief's edge and `split`.

    thickness: optional callable (xs, ys) -> full section thickness [m] at tooth-axis
    positions xs, ys the healthy (relieved) half-thickness there (a faulted slice,
    `gearjax.mesh.faults`: a recessed flank or a cracked root); default 2 ys. split:
    optional x [m] on the flank where the section jumps (a crack tip), made a panel
    boundary so the quadrature stays exact on either side.
    width: optional callable xs -> the section's width relative to the face width (a tooth
    treated as one beam of a reduced width, the group's breakage convention,
    `gearjax.mesh.faults.ToothBreakage(model="beam")`): area and inertia scale with it in
    the bending, shear and axial integrals; the fillet term is left to the caller.
    angle: optional array (r_c's shape) [rad] added to the load angle (the group's
    through-face convention: the force turns while the contact crosses the cut).
    centroid: optional callable (xs, ys) -> offset [m] of the section's centroid from the
    tooth axis towards the loaded flank (an asymmetric recessed section): the axial
    force's lever about it is y_c - centroid.
    """
    prof = tooth_profile(pair, which)
    w = pair.wheel(which)
    s_c = jnp.sqrt(jnp.maximum(r_c**2 - w.r_base**2, 0.0))
    xc, yc0, alpha_r, psi = involute_point(pair, which, s_c)
    yc = yc0 - relief(pair, xc, prof.x_tip, prof.relief_depth)
    if load_angle == "local":
        a1 = alpha_r - psi              # angle of the line of action to the tooth normal
    else:
        a1 = jnp.broadcast_to(pair.alpha_t, jnp.shape(r_c))
    if angle is not None:
        a1 = a1 + angle
    ca, sa = jnp.cos(a1), jnp.sin(a1)
    E, G = pair.E, pair.G

    def panel(lo, hi, nodes):
        # Gauss-Legendre in the outline's parameter p on [lo, hi] (hi may be a vector of
        # contact points); nodes(p) -> (x, y, dx/dp)
        lo, hi = jnp.broadcast_to(lo, jnp.shape(s_c)), jnp.broadcast_to(hi, jnp.shape(s_c))
        half = 0.5 * (hi - lo)
        xs, ys, dxdp = nodes(lo[..., None] + half[..., None] * (_GL_X + 1.0))
        ww = half[..., None] * _GL_W * dxdp
        if thickness is None:
            area = 2.0 * ys                      # per unit width
        else:
            area = thickness(xs, ys)             # faulted section (per unit width)
        inertia = area**3 / 12.0
        if width is not None:                    # I = W_x t^3 / 12, A = W_x t (per unit face width)
            wr = width(xs)
            area, inertia = area * wr, inertia * wr
        lever = yc[..., None] if centroid is None else yc[..., None] - centroid(xs, ys)
        moment = ca[..., None] * (xc[..., None] - xs) - sa[..., None] * lever
        bend = jnp.sum(ww * moment**2 / inertia, -1) / E
        inv_area = jnp.sum(ww / area, -1)
        return bend, inv_area

    # the flank's panel ends in roll distance: the relief's edge and the section's jump
    # (`split`), each clipped into [s0, s_c]
    flank = lambda s: flank_nodes(pair, which, prof, s)      # noqa: E731
    cuts = [prof.s_relief]
    if split is not None:
        cuts.append(roll_at(pair, which, prof, split))
    cuts = [jnp.clip(c, prof.s0, s_c) for c in cuts]
    if len(cuts) == 2:
        cuts = [jnp.minimum(*cuts), jnp.maximum(*cuts)]
    edges = [prof.s0] + cuts + [s_c]
    parts = [panel(prof.a_root, prof.a_base, lambda a: fillet_nodes(prof, a))]
    parts += [panel(lo, hi, flank) for lo, hi in zip(edges[:-1], edges[1:])]
    bending = sum(p[0] for p in parts)
    inv_area = sum(p[1] for p in parts)
    shear = 1.2 * ca**2 * inv_area / G
    axial = sa**2 * inv_area / E
    # Sainsot fillet foundation (Eq. 11): u_f from the root circle to where the line of
    # action crosses the tooth axis; S_f = 2 r_f theta_f; h_f = r_f / r_bore.
    u_f = xc - yc * jnp.tan(a1) - prof.r_root
    S_f = 2.0 * prof.r_root * prof.theta_f
    h_f = prof.r_root / pair.r_bore
    tf = prof.theta_f
    Ls, Ms, Ps, Qs = (_sainsot(k, h_f, tf) for k in "LMPQ")
    us = u_f / S_f
    fillet = ca**2 / E * (Ls * us**2 + Ms * us + Ps * (1.0 + Qs * jnp.tan(a1) ** 2))
    return {"bending": bending, "shear": shear, "axial": axial, "fillet": fillet}


class StiffnessTable(eqx.Module):
    """Slice stiffness per unit width k'(lam) [N/m per m] on a uniform lam grid, with its
    exact running integral K(lam) = int_0^lam k' (of the piecewise-linear k')."""

    k: jnp.ndarray          # (n,)
    K: jnp.ndarray          # (n,)

    @property
    def h(self):
        return 1.0 / (self.k.shape[-1] - 1)

    def value(self, lam):
        """k'(lam), clamped to the path ends outside [0, 1]."""
        n = self.k.shape[-1]
        grid = jnp.linspace(0.0, 1.0, n)
        return jnp.interp(jnp.clip(lam, 0.0, 1.0), grid, self.k)

    def integral(self, lam):
        """K(lam) for lam in [0, 1] (clipped)."""
        n = self.k.shape[-1]
        h = 1.0 / (n - 1)
        lam = jnp.clip(lam, 0.0, 1.0)
        i = jnp.clip(jnp.floor(lam / h).astype(jnp.int32), 0, n - 2)
        d = lam - i * h
        k0, k1 = self.k[i], self.k[i + 1]
        return self.K[i] + k0 * d + (k1 - k0) * d**2 / (2.0 * h)

    def integral2(self, lam):
        """G(lam) = int_0^lam K(clip(x, 0, 1)) dx for any real lam: 0 below 0, the exact
        (piecewise-cubic) integral of K on [0, 1], K(1) (lam - 1) added above 1. Its
        derivative K(clip(lam)) is continuous, so G is C1 in lam."""
        n = self.k.shape[-1]
        h = 1.0 / (n - 1)
        k0, k1, K0 = self.k[:-1], self.k[1:], self.K[:-1]
        seg = K0 * h + k0 * h**2 / 2.0 + (k1 - k0) * h**2 / 6.0          # int of K over segment i
        G = jnp.concatenate([jnp.zeros(1), jnp.cumsum(seg)])
        x = jnp.clip(lam, 0.0, 1.0)
        i = jnp.clip(jnp.floor(x / h).astype(jnp.int32), 0, n - 2)
        d = x - i * h
        a, b = self.k[i], self.k[i + 1]
        inner = G[i] + self.K[i] * d + a * d**2 / 2.0 + (b - a) * d**3 / (6.0 * h)
        return inner + self.K[-1] * jnp.maximum(lam - 1.0, 0.0)


def stiffness_table(pair: GearPair, options: GMSOptions = GMSOptions()) -> StiffnessTable:
    """Tabulate k'(lam) = 1 / (1/k_h' + sum_wheels (bending + shear + axial + fillet)) (Eq. 6)."""
    lam = jnp.linspace(0.0, 1.0, options.n_table)
    r_p, r_g = contact_radii(pair, lam, options.path)
    cp = slice_compliances(pair, "pinion", r_p, options.load_angle)
    cg = slice_compliances(pair, "gear", r_g, options.load_angle)
    comp = 1.0 / hertz_stiffness_per_width(pair) + sum(cp.values()) + sum(cg.values())
    k = 1.0 / comp
    h = 1.0 / (options.n_table - 1)
    K = jnp.concatenate([jnp.zeros(1), jnp.cumsum(0.5 * h * (k[1:] + k[:-1]))])
    return StiffnessTable(k=k, K=K)


def _lag(pair: GearPair):
    """r = eps_beta / eps_alpha: the path lag, in lam, between the two face ends."""
    return pair.eps_beta / pair.eps_alpha


def single_pair_stiffness(pair: GearPair, table: StiffnessTable, lam_lead,
                          options: GMSOptions = GMSOptions(), n_slices: Optional[int] = None):
    """Stiffness of one tooth pair [N/m] when its leading slice is at lam_lead (Eq. 5).

    The pair is in contact for lam_lead in [0, 1 + r], r = eps_beta / eps_alpha. A spur
    pair (r = 0) has every slice at the same profile height: W k'(lam_lead).
    """
    r = _lag(pair)
    lam_lead = jnp.asarray(lam_lead)
    spur = r < 1e-12
    safe = eqx.tree_at(lambda p: p.beta, pair, jnp.where(spur, 0.1, pair.beta))   # r > 0 where unused
    inside = (lam_lead >= 0.0) & (lam_lead <= 1.0)
    spur_val = jnp.where(inside, options.method.spur_width(pair) * table.value(lam_lead), 0.0)
    if options.mode == "paper" and n_slices is None:
        raise ValueError("n_slices is required in paper mode")
    hel = options.method.helical_pair(safe, table, lam_lead, n_slices)
    return jnp.where(spur, spur_val, hel)


def paper_slices(pair: GearPair, table: StiffnessTable, lam_lead, options: GMSOptions, n_slices: int):
    """Table-1 slices of "paper" mode (helical): (lam_n, k_n), shape lam_lead.shape +
    (n_slices,): slice n meets its mate at W_cont - n W_slice, lam_n = that position on
    the path of contact, k_n = W_slice k'(lam_n) [N/m] (0 where not in contact)."""
    W = pair.width
    r = _lag(pair)
    r_safe = jnp.where(r < 1e-12, 1.0, r)
    ws = options.slice_width_um * 1e-6
    lam_lead = jnp.asarray(lam_lead)
    n = jnp.arange(1, n_slices + 1, dtype=jnp.float64)
    w_max = W / r_safe                                  # Eq. 3 (path-of-contact reading)
    w_cont = lam_lead[..., None] * w_max                # Eq. 4
    c = jnp.ceil(w_cont / ws - 1e-9)
    m = jnp.ceil(w_max / ws - 1e-9)
    n_end = jnp.minimum(c, jnp.floor(W / ws + 1e-9))
    n_start = jnp.maximum(1.0, c - m)
    active = (n >= n_start) & (n <= n_end) & (w_cont > 0) & (w_cont < (W + w_max))
    lam_n = (w_cont - n * ws) / w_max
    return lam_n, jnp.where(active, ws * table.value(lam_n), 0.0)


def default_n_pairs(eps_gamma: float) -> int:
    """ceil(eps_gamma) pairs can share the mesh (Eq. 13)."""
    return int(math.ceil(eps_gamma - 1e-12))


def mesh_stiffness(pair: GearPair, table: StiffnessTable, tau, options: GMSOptions = GMSOptions(),
                   n_pairs: int = 4, n_slices: Optional[int] = None):
    """Total GMS [N/m] at mesh phase tau (in mesh periods since a pair engaged), Eqs. 12-13.

    tau may be any real array; the result is periodic with period 1.
    """
    t = jnp.mod(jnp.asarray(tau), 1.0)
    j = jnp.arange(n_pairs, dtype=jnp.float64)
    lam = (t[..., None] + j) / pair.eps_alpha
    k = single_pair_stiffness(pair, table, lam, options, n_slices)
    return jnp.sum(k, -1)


def mesh_stiffness_cells(pair: GearPair, table: StiffnessTable, n_phase: int, n_pairs: int = 4):
    """Smooth-mode GMS [N/m] averaged over the n_phase cells of one mesh period: value j is
    the mean of `mesh_stiffness` over tau in [(j - 1/2) / n, (j + 1/2) / n] (Eqs. 12-13),
    exact through the antiderivative in lam of the single-pair stiffness (helical:
    W / r (G(lam) - G(lam - r)), G = `StiffnessTable.integral2`; spur: W K(lam)).

    A point sample of the GMS is a kinked function of the geometry wherever a contact
    boundary (a pair entering or leaving, a face end) crosses a sample phase, a spur
    pair's step even a jump; the cell mean moves continuously (C1) with the boundary, so
    the table, and the solve through it, are smooth in the geometry."""
    r = _lag(pair)
    spur = r < 1e-12
    r_safe = jnp.where(spur, 1.0, r)
    d = 1.0 / n_phase
    tau = jnp.arange(n_phase, dtype=jnp.float64) * d
    j = jnp.arange(-1, n_pairs, dtype=jnp.float64)       # pair -1: the last cell reaches past tau = 1

    def prim(t):                                          # antiderivative in tau, summed over pairs
        lam = (t[:, None] + j) / pair.eps_alpha
        hel = pair.width / r_safe * (table.integral2(lam) - table.integral2(lam - r_safe))
        sp = pair.width * table.integral(lam)
        return jnp.sum(jnp.where(spur, sp, hel), -1) * pair.eps_alpha

    return (prim(tau + 0.5 * d) - prim(tau - 0.5 * d)) / d


def load_moments(pair: GearPair, table: StiffnessTable, tau, options: GMSOptions = GMSOptions(),
                 n_pairs: int = 4, n_slices: Optional[int] = None, n_strips: int = 256):
    """Where the mesh stiffness sits across the face at mesh phase tau: (m1, m2), the
    stiffness-weighted mean of u and of u^2 over the contact lines of all pairs in mesh,
    u = z_lead - W/2 [m] the axial position from the face centre (z_lead from the face end
    that enters contact first, as the slices of Eq. 5 and Table 1). The mesh force's
    resultant acts at u = m1 (the load centre); its tilting stiffness is K m2.

    Smooth mode: n_strips strips, strip k at lam = lam_lead - r zeta_k (each strip's own
    second moment dz^2 / 12 included, so a uniform load gives W^2 / 12 exactly); paper
    mode (helical): the Table-1 slices at z_n = (n - 1/2) W_slice. Spur pairs load the
    whole width at one profile height: (0, W^2 / 12) for every phase."""
    W = pair.width
    t = jnp.mod(jnp.asarray(tau, jnp.float64), 1.0)
    lam_lead = (t[..., None] + jnp.arange(n_pairs, dtype=jnp.float64)) / pair.eps_alpha      # (..., P)
    r = _lag(pair)
    if options.mode == "paper":
        ws = options.slice_width_um * 1e-6
        safe = eqx.tree_at(lambda p: p.beta, pair, jnp.where(r < 1e-12, 0.1, pair.beta))
        _, k = paper_slices(safe, table, lam_lead, options, n_slices)                          # (..., P, n)
        u = (jnp.arange(n_slices, dtype=jnp.float64) + 0.5) * ws - 0.5 * W
        u2 = u**2 + ws**2 / 12.0
    else:
        zeta = (jnp.arange(n_strips, dtype=jnp.float64) + 0.5) / n_strips
        lam = lam_lead[..., None] - r * zeta
        inside = (lam >= 0.0) & (lam <= 1.0)
        k = jnp.where(inside, table.value(jnp.clip(lam, 0.0, 1.0)), 0.0)
        u = (zeta - 0.5) * W
        u2 = u**2 + (W / n_strips) ** 2 / 12.0
    K0 = jnp.sum(k, (-1, -2))
    pos = K0 > 0
    safe0 = jnp.where(pos, K0, 1.0)
    m1 = jnp.where(pos, jnp.sum(k * u, (-1, -2)) / safe0, 0.0)
    m2 = jnp.where(pos, jnp.sum(k * u2, (-1, -2)) / safe0, W**2 / 12.0)
    spur = r < 1e-12
    return jnp.where(spur, 0.0, m1), jnp.where(spur, W**2 / 12.0, m2)


def load_moments_cycle(cfg: GearPairConfig, options: GMSOptions = GMSOptions(), n_points: int = 512):
    """(tau, m1, m2) of `load_moments` over one mesh cycle for a config (validated)."""
    options.check_against(cfg)
    n_points = _checks.integer("n_points", n_points, 2, 10_000_000)
    if cfg.crowning_um > 0:
        raise ValueError("load moments of a crowned pair (crowning_um > 0) depend on the load: not supported")
    pair = cfg.to_runtime()
    n_pairs = default_n_pairs(float(pair.eps_gamma)) + 1
    tau = jnp.arange(n_points) / n_points
    m1, m2 = _moments_jit(pair, tau, options, n_pairs, n_slices_for(cfg, options))
    return tau, m1, m2


@eqx.filter_jit
def _moments_jit(pair, tau, options, n_pairs, n_slices):
    return load_moments(pair, stiffness_table(pair, options), tau, options, n_pairs, n_slices)


def n_slices_for(cfg: GearPairConfig, options: GMSOptions) -> Optional[int]:
    """Number of slices of "paper" mode: floor(W / W_slice) (None in smooth mode)."""
    return options.method.n_slices(cfg.face_width_mm)


def gms_table(pair: GearPair, table: StiffnessTable, n_phase: int, options: GMSOptions = GMSOptions(),
              n_pairs: int = 4, n_slices: Optional[int] = None):
    """The simulator's GMS table [N/m] at phases j / n_phase, j = 0 .. n_phase - 1, sampled
    as `options.table_sampling` says (cell means or point values)."""
    if options.table_sampling == "cell":
        return mesh_stiffness_cells(pair, table, n_phase, n_pairs)
    return mesh_stiffness(pair, table, jnp.arange(n_phase) / n_phase, options, n_pairs, n_slices)
