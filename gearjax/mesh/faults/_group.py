"""The group's spur-model conventions (read from its code; docs/faults.md), for the
`bgu_spur_17_38` comparisons: the through-face cut (`FaceFault(contact="bgu")`: its
whole-mesh displacement, its compliance with the load turned over the cut, the turning line
of action) and the wide-beam breakage (`ToothBreakage(model="beam")`: the contact width's
share of Hertz and the fillet foundations).
"""
from __future__ import annotations

import jax.numpy as jnp

from ..geometry import GearPair, GearPairConfig
from ..profile import involute_point, tooth_profile
from ..stiffness import GMSOptions, contact_radii, hertz_stiffness_per_width, slice_compliances
from ._cuts import _bulge, _compliance, _crossings, _cut_edges
from ._specs import FaceFault, fault_period


def through_bgu_displacement(pair: GearPair, f, options: GMSOptions, n_f: int = 2049):
    """The group's through-face displacement (`FaceFault(contact="bgu")`; its spur model's
    `calcFaultDispMeshForceT`, read from its code): (h [m], lam_a, lam_b). While the
    faulted pair's path position lam crosses [lam_a, lam_b] (its contact point between the
    cut's edges), the mesh sees the displacement -h (1 - cos 2 pi rho) / 2, rho = (lam -
    lam_a) / (lam_b - lam_a), times the whole mesh stiffness. h is the healthy flank's
    largest distance from the chord between the cut's edges, plus the same on the other
    wheel's flank between the points that meet those edges (independent of the cut's
    depth)."""
    cut = _cut_edges(pair, f.wheel, f.start, f.end, options, n_f)
    other, (xs, _, xe) = cut["other"], cut["x"]
    r_o = cut["r_mate"][::2]
    x_o, _, _, _ = involute_point(pair, other, jnp.sqrt(jnp.maximum(r_o**2 - pair.wheel(other).r_base**2, 0.0)))
    h = _bulge(cut["geo"]["prof"], xs, xe) + _bulge(tooth_profile(pair, other), x_o[0], x_o[1])
    return (h, *cut["span"])


def _through_bgu_compliance(pair, which, options, cut, thickness, centroid):
    """The group's through-face stiffness (`FaceFault(contact="bgu")`, read from its spur
    model's code): the faulted tooth's compliance per unit width on the profile grid, with
    the mate's change added (the two are in series). While the contact crosses the cut
    (tooth heights xs..xe, middle xm), the contact stays at the nearer edge (xs below xm,
    xe above) and the force turns: the load angle gains d_alpha = L(r_edge) - L(r), L(r) =
    sqrt(r^2 - r_b^2) / r_b on the mate, r running linearly in height from the mate's
    radius at that edge to its radius at xm (so it jumps at xm). Every term (Eqs. 8-11)
    takes the turned angle; the faulted tooth's section is the recessed one, bent about
    its shifted centroid."""
    geo, other, roll, m3, l_edge = cut["geo"], cut["other"], cut["roll"], cut["r_mate"], cut["lam"]
    xs, xm, xe = cut["x"]
    lam, x_c = geo["lam"], geo["x"]
    rpa, rga = contact_radii(pair, lam, options.path)
    m_all = rga if which == "pinion" else rpa
    low = (x_c >= xs) & (x_c <= xm)
    high = (x_c > xm) & (x_c <= xe)
    r_lo = m3[0] + (m3[1] - m3[0]) * (x_c - xs) / (xm - xs)
    r_hi = m3[1] + (m3[2] - m3[1]) * (x_c - xm) / (xe - xm)
    d_alpha = jnp.where(low, roll(m3[0]) - roll(r_lo), jnp.where(high, roll(m3[2]) - roll(r_hi), 0.0))
    r_self = jnp.where(low, jnp.interp(l_edge[0], lam, geo["r"]),
                       jnp.where(high, jnp.interp(l_edge[2], lam, geo["r"]), geo["r"]))
    r_mate = jnp.where(low, m3[0], jnp.where(high, m3[2], m_all))
    c_self = _compliance(pair, which, r_self, options, thickness=thickness, angle=d_alpha, centroid=centroid)
    return c_self + _compliance(pair, other, r_mate, options, angle=d_alpha) - _compliance(pair, other, m_all, options)


def _beam_width_compliance(pair, which, options, geo, z_cut_at):
    """The group's wide-beam breakage (`ToothBreakage(model="beam")`): what the contact
    width W_x(x_c) = W - z_cut(x_c) adds to this wheel's compliance per unit face width.
    Hertz (Eq. 7) and the fillet foundations (Eq. 11) of both wheels scale with W / W_x(x_c)
    (the group's model uses the reduced width in all three); all of it is carried by the
    faulted wheel's table, the pair's compliances being in series."""
    other = "gear" if which == "pinion" else "pinion"
    r_p, r_g = contact_radii(pair, geo["lam"], options.path)
    r_self, r_other = (r_p, r_g) if which == "pinion" else (r_g, r_p)
    c_h = 1.0 / hertz_stiffness_per_width(pair)
    f_self = slice_compliances(pair, which, r_self, options.load_angle)["fillet"]
    f_other = slice_compliances(pair, other, r_other, options.load_angle)["fillet"]
    w_c = 1.0 - z_cut_at(geo["x"]) / pair.width
    return (c_h + f_self + f_other) * (1.0 / w_c - 1.0)


def bgu_line_of_action(cfg: GearPairConfig, faults, tau, options: GMSOptions = GMSOptions(), n_fine: int = 2049):
    """The group's turning line of action over a through-face cut (`FaceFault(contact="bgu")`;
    its spur model's `calcAlphaCyc`, read from its code): the angle [rad] added to the
    pressure angle of the mesh stiffness's direction at mesh phases tau, or None when no
    fault uses that convention. While the faulted pair crosses the cut (rho from 0 to 1, as
    `through_bgu_displacement`), with R_s, R_m, R_e the mate's radii meeting the cut's start
    edge, middle height and end edge and L(r) = sqrt(r^2 - r_b^2) / r_b: L(R_s) - L(r) with r
    from R_s to R_m over rho < 1/2, then L(R_e) - L(r) with r from R_m to R_e (the
    reference's order in time). Its displacement force keeps the nominal direction."""
    bgu = [f for f in faults if isinstance(f, FaceFault) and f.contact == "bgu"]
    if not bgu:
        return None
    pair = cfg.to_runtime()
    P = fault_period(cfg, faults)
    tau = jnp.asarray(tau, jnp.float64)
    out = jnp.zeros_like(tau)
    for f in bgu:
        cut = _cut_edges(pair, f.wheel, f.start, f.end, options, n_fine)
        R_s, R_m, R_e = cut["r_mate"]
        roll = cut["roll"]
        for rho in _crossings(cfg, pair, f, tau, P, cut["span"]):
            first = roll(R_s) - roll(R_s + (R_m - R_s) * 2.0 * rho)
            second = roll(R_e) - roll(R_m + (R_e - R_m) * (2.0 * rho - 1.0))
            out = out + jnp.where((rho > 0.0) & (rho < 1.0), jnp.where(rho < 0.5, first, second), 0.0)
    return out
