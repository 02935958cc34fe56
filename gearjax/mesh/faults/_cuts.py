"""The geometry of a faulted tooth: the fine profile grid of a wheel's contact
(`_wheel_geometry`: path position lam, contact radius and height, the u = 0, 1 ends), the
contact's position at a height and the smooth cell fractions of the lost-contact masks, a
recess's depth along the flank's normal (straight and circular cuts), a cut's edges and its
crossings by the faulted pair, and a slice's compliance per unit width (Eqs. 8-11).
"""
from __future__ import annotations

import jax.numpy as jnp

from ..geometry import GearPair, GearPairConfig
from ..profile import involute_point, tooth_profile
from ..stiffness import GMSOptions, contact_radii, slice_compliances


def _wheel_geometry(pair: GearPair, which: str, options: GMSOptions, n_f: int) -> dict:
    """The fine profile grid of one wheel's contact: lam (n_f,), contact radius, x and
    flank slope at the contact; the first-contact and tip x (the u = 0, 1 ends)."""
    lam = jnp.linspace(0.0, 1.0, n_f)
    r_p, r_g = contact_radii(pair, lam, options.path)
    r = r_p if which == "pinion" else r_g
    w = pair.wheel(which)
    s = jnp.sqrt(jnp.maximum(r**2 - w.r_base**2, 0.0))
    x, _, _, _ = involute_point(pair, which, s)
    prof = tooth_profile(pair, which)
    x_first = x[0] if which == "pinion" else x[-1]
    return {"lam": lam, "r": r, "x": x, "prof": prof, "x_first": x_first, "x_tip": prof.x_tip}


def _chord(geo, xs, xe):
    prof = geo["prof"]
    ys, ye = jnp.interp(xs, prof.x, prof.y), jnp.interp(xe, prof.x, prof.y)
    return jnp.sqrt((xe - xs) ** 2 + (ye - ys) ** 2)


def _lam_at(geo, which, x_thr):
    """lam where the contact point is at height x_thr (x(lam) monotone: increasing on the
    pinion, decreasing on the gear)."""
    lam, x = geo["lam"], geo["x"]
    if which == "pinion":
        return jnp.interp(x_thr, x, lam)
    return jnp.interp(x_thr, x[::-1], lam[::-1])


def _cell_fraction(lam, lo, hi):
    """Fraction of each profile cell [lam_i - h/2, lam_i + h/2] inside [lo, hi]
    (continuous in lo, hi: the smooth lost-contact mask)."""
    h = lam[1] - lam[0]
    a = jnp.maximum(lam - 0.5 * h, jnp.minimum(lo, hi))
    b = jnp.minimum(lam + 0.5 * h, jnp.maximum(lo, hi))
    return jnp.clip((b - a) / h, 0.0, 1.0)


def _above_fraction(geo, which, x_thr):
    """Cell fraction of the contact path where the contact point is above x_thr."""
    lt = _lam_at(geo, which, x_thr)
    lam = geo["lam"]
    if which == "pinion":        # x grows with lam
        return _cell_fraction(lam, lt, 2.0)
    return _cell_fraction(lam, -1.0, lt)


def _normal_gap_line(phi, s, d_y):
    """Distance [m] from a flank point along the flank's inward normal to a straight cut
    that lies d_y below it (tooth frame: flank at angle phi to the tooth axis, the cut's
    slope angle s): d_y cos s / cos(phi + s) (d_y cos phi when the cut is parallel to the
    flank; the group's destruction displacement, `faultDisplacement`)."""
    return d_y * jnp.cos(s) / jnp.cos(phi + s)


def _normal_gap_circle(x, y, phi, xm, ym, R, d_y):
    """Distance [m] from flank points (x, y) along the flank's inward normal (-sin phi,
    -cos phi) to the circle (centre xm, ym, radius R) of a face fault, where the cut lies
    d_y > 0 below the flank (0 elsewhere): the root of |P + d n - C| = R beyond P."""
    dx, dy = x - xm, y - ym
    dn = -jnp.sin(phi) * dx - jnp.cos(phi) * dy
    disc = jnp.maximum(dn**2 + R**2 - (dx**2 + dy**2), 1e-30)      # > 0: finite gradient where unused
    return jnp.where(d_y > 0.0, jnp.maximum(-dn + jnp.sqrt(disc), 0.0), 0.0)


def _bulge(prof, x1, x2, n: int = 257):
    """Largest distance [m] of a tooth outline (prof: x, y) from its chord between the
    heights x1 and x2."""
    xs = x1 + (x2 - x1) * jnp.linspace(0.0, 1.0, n)
    ys = jnp.interp(xs, prof.x, prof.y)
    y1, y2 = ys[0], ys[-1]
    c = jnp.sqrt((x2 - x1) ** 2 + (y2 - y1) ** 2)
    return jnp.max(jnp.abs((x2 - x1) * (ys - y1) - (y2 - y1) * (xs - x1))) / c


def _cut_edges(pair: GearPair, which: str, start: float, end: float, options: GMSOptions, n_f: int) -> dict:
    """A cut between the profile positions start and end of a tooth of `which`: the fine
    profile grid (`_wheel_geometry`), the edges' and middle's heights x (3,) [m], their
    path positions lam (3,), the mate's radii r_mate (3,) [m] that meet them, and the
    mate's roll L(r) = sqrt(r^2 - r_b^2) / r_b (the group's through-face convention)."""
    other = "gear" if which == "pinion" else "pinion"
    geo = _wheel_geometry(pair, which, options, n_f)
    span = geo["x_tip"] - geo["x_first"]
    xs, xe = geo["x_first"] + start * span, geo["x_first"] + end * span
    x3 = jnp.stack([xs, 0.5 * (xs + xe), xe])
    lam3 = jnp.stack([_lam_at(geo, which, v) for v in x3])
    rp3, rg3 = contact_radii(pair, lam3, options.path)
    rb = pair.wheel(other).r_base

    def roll(r):
        return jnp.sqrt(jnp.maximum(r**2 - rb**2, 0.0)) / rb
    return {"geo": geo, "other": other, "x": x3, "lam": lam3, "r_mate": rg3 if which == "pinion" else rp3,
            "roll": roll, "span": (jnp.minimum(lam3[0], lam3[2]), jnp.maximum(lam3[0], lam3[2]))}


def _crossings(cfg: GearPairConfig, pair: GearPair, f, tau, P: int, span):
    """The faulted tooth's crossings of a cut over the fault period P: for each pair q that
    holds the tooth (q = tooth mod its wheel's teeth), rho(tau) = (lam - lam_a) / (lam_b -
    lam_a), the crossing's fraction at mesh phases tau (in (0, 1) while it crosses)."""
    la, lb = span
    z = cfg.teeth_pinion if f.wheel == "pinion" else cfg.teeth_gear
    return [(jnp.mod(tau - q, P) / pair.eps_alpha - la) / (lb - la) for q in range(f.tooth, P, z)]


def _compliance(pair, which, r, options, thickness=None, split=None, width=None, angle=None, centroid=None):
    cp = slice_compliances(pair, which, r, options.load_angle, thickness=thickness, split=split, width=width,
                           angle=angle, centroid=centroid)
    return sum(cp.values())
