"""Tooth profile in the tooth frame: involute flank, root fillet, tip relief.

The tooth frame has its x axis along the tooth's symmetry line (from the wheel
centre, so x is close to the radius) and y the half-thickness of the tooth at x.
All functions are pure jnp functions of a `GearPair` and differentiable in its
parameters.

- Involute (transverse section): a point at roll distance s from the base-circle
  tangency has radius r = sqrt(r_b^2 + s^2), profile angle alpha_r = atan(s / r_b) and
  angular half-thickness psi(r) = pi / (2 z) + inv(alpha_t) - inv(alpha_r) (zero
  backlash, no profile shift; inv(a) = tan(a) - a).
- Root fillet (when the root circle lies below the base circle): a circular arc tangent
  to the root circle on the tooth-space centre line that meets the involute at the base
  circle (the construction of the group's public spur model, arXiv:2410.05073). The
  tooth then spans the whole pitch at the root: theta_f = pi / z.
- Parabolic tip relief: half-thickness reduced by depth * ((x - x_0) / L)^2 over the
  last L of height below the tip.
"""
from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from .geometry import GearPair

__all__ = ["ToothProfile", "tooth_profile", "involute_point", "fillet_nodes", "flank_nodes", "roll_at",
           "N_FILLET", "N_INVOLUTE"]

N_FILLET = 48
N_INVOLUTE = 160


def _inv(a):
    return jnp.tan(a) - a


class ToothProfile(eqx.Module):
    """Sampled tooth outline of one wheel in the tooth frame [m].

    x, y: (N,) strictly increasing x with half-thickness y (tip relief applied).
    x_root: x of the root-chord (fillet meets the root circle), the integration start.
    x_base: x where the flank leaves the fillet (involute start).
    theta_f: half angle of the tooth at the root circle [rad] (Sainsot's theta_f).
    The outline's own parameters (the exact outline, for the quadratures of
    `gearjax.mesh.stiffness.slice_compliances`): the fillet arc, centre (cx, cy) [m], radius
    rho [m], from angle a_root to a_base [rad] (a_root = a_base: no fillet); the involute
    from roll distance s0 [m] (0 with a fillet) to s_tip, its sampled (x_inv, s_inv) the
    starting guess of `roll_at`; s_relief the roll distance of the relief's edge.
    """

    x: jnp.ndarray
    y: jnp.ndarray
    x_root: jnp.ndarray
    x_base: jnp.ndarray
    x_tip: jnp.ndarray
    relief_depth: jnp.ndarray
    theta_f: jnp.ndarray
    r_root: jnp.ndarray
    r_base: jnp.ndarray
    psi_b: jnp.ndarray
    cx: jnp.ndarray
    cy: jnp.ndarray
    rho: jnp.ndarray
    a_root: jnp.ndarray
    a_base: jnp.ndarray
    s0: jnp.ndarray
    s_tip: jnp.ndarray
    s_relief: jnp.ndarray
    x_inv: jnp.ndarray
    s_inv: jnp.ndarray


def involute_point(pair: GearPair, which: str, s):
    """Tooth-frame point of the involute at roll distance s [m] (s >= 0).

    Returns (x, y, alpha_r, psi): coordinates [m], profile angle and angular
    half-thickness [rad] at that point (relief not applied).
    """
    w = pair.wheel(which)
    alpha_r = jnp.arctan2(s, w.r_base)
    r = jnp.sqrt(w.r_base**2 + s**2)
    psi = jnp.pi / (2.0 * w.z) + _inv(pair.alpha_t) - (s / w.r_base - alpha_r)
    return r * jnp.cos(psi), r * jnp.sin(psi), alpha_r, psi


def relief_depth(pair: GearPair, y_edge, y_tip):
    """Half-thickness removed at the tip [m], y_edge and y_tip the unrelieved outline's
    half-thickness at the relief's edge (x_tip - L) and at the tip [m].

    "removal" convention: the configured depth itself. "bgu" convention (the group's
    public model): the relieved tip half-thickness is y(x_tip - L) - depth, i.e. the depth
    is measured from the edge of the relief, so the removal is depth - (y_edge - y_tip).
    """
    bgu = pair.relief_depth - (y_edge - y_tip)
    return jnp.where(pair.relief_bgu > 0.5, bgu, pair.relief_depth)


def relief(pair: GearPair, x, x_tip, depth):
    """Parabolic tip relief: material removed from the half-thickness at x [m],
    depth * t^2 with t = (x - (x_tip - L)) / L on the last L of height (zero slope at
    the edge, so the relieved outline stays tangent to the flank)."""
    L = pair.relief_length
    t = jnp.clip((x - (x_tip - L)) / L, 0.0, 1.0)
    return pair.relief_on * depth * t**2


def tooth_profile(pair: GearPair, which: str) -> ToothProfile:
    """Sample the tooth outline of "pinion" or "gear" (N_FILLET + N_INVOLUTE points)."""
    w = pair.wheel(which)
    rb, rf, ra = w.r_base, w.r_root, w.r_tip
    has_fillet = rf < rb
    s_tip = jnp.sqrt(ra**2 - rb**2)
    # --- no fillet: the involute runs down to the root circle
    s_rf = jnp.sqrt(jnp.maximum(rf**2 - rb**2, 1e-30))
    s0 = jnp.where(has_fillet, 0.0, s_rf)
    s_split = s0 + 0.15 * (s_tip - s0)
    t_inv = jnp.linspace(0.0, 1.0, N_INVOLUTE)
    s_inv = s0 + (s_tip - s0) * t_inv**1.5
    xi, yi, _, psi_i = involute_point(pair, which, s_inv)
    t_low = jnp.linspace(0.0, 1.0, N_FILLET + 1)[:-1]
    xl, yl, _, _ = involute_point(pair, which, s_rf + (s_split - s_rf) * t_low)
    xi_nf, yi_nf, _, _ = involute_point(pair, which, s_split + (s_tip - s_split) * t_inv**1.5)
    _, _, _, psi_rf = involute_point(pair, which, s_rf)
    # --- fillet arc: tangent to the root circle on the tooth-space centre line (polar
    # angle pi/z), through the involute start B on the base circle (as that model).
    psi_b = jnp.pi / (2.0 * w.z) + _inv(pair.alpha_t)
    B = jnp.stack([rb * jnp.cos(psi_b), rb * jnp.sin(psi_b)])
    rf_safe = jnp.where(has_fillet, rf, 0.9 * rb)
    gam = jnp.pi / w.z
    c = jnp.cos(gam - psi_b)
    rho = (2 * rf_safe * rb * c - rf_safe**2 - rb**2) / (2 * (rf_safe - rb * c))
    C = (rf_safe + rho) * jnp.stack([jnp.cos(gam), jnp.sin(gam)])
    T = rf_safe * jnp.stack([jnp.cos(gam), jnp.sin(gam)])
    ang_T = jnp.arctan2(T[1] - C[1], T[0] - C[0])
    ang_B = jnp.arctan2(B[1] - C[1], B[0] - C[0])
    # unwrap so the arc runs the short way from T to B
    ang_B = ang_T + jnp.mod(ang_B - ang_T + jnp.pi, 2 * jnp.pi) - jnp.pi
    a = ang_T + (ang_B - ang_T) * t_low
    xf = C[0] + rho * jnp.cos(a)
    yf = C[1] + rho * jnp.sin(a)
    x = jnp.where(has_fillet, jnp.concatenate([xf, xi]), jnp.concatenate([xl, xi_nf]))
    y = jnp.where(has_fillet, jnp.concatenate([yf, yi]), jnp.concatenate([yl, yi_nf]))
    x_tip = x[-1]
    theta_f = jnp.where(has_fillet, gam, psi_rf)
    x_base = jnp.where(has_fillet, B[0], x[0])
    prof = ToothProfile(x=x, y=y, x_root=x[0], x_base=x_base, x_tip=x_tip, relief_depth=jnp.zeros(()),
                        theta_f=theta_f, r_root=rf, r_base=rb, psi_b=psi_b, cx=C[0], cy=C[1], rho=rho, a_root=ang_T,
                        a_base=jnp.where(has_fillet, ang_B, ang_T), s0=s0, s_tip=s_tip, s_relief=jnp.zeros(()),
                        x_inv=xi, s_inv=s_inv)
    # the relief's depth from the exact outline at its edge (the involute there)
    s_relief = roll_at(pair, which, prof, x_tip - pair.relief_length)
    depth = relief_depth(pair, involute_point(pair, which, s_relief)[1], y[-1])
    return eqx.tree_at(lambda p: (p.y, p.relief_depth, p.s_relief), prof,
                       (y - relief(pair, x, x_tip, depth), depth, s_relief))


def fillet_nodes(prof: ToothProfile, a):
    """The root fillet at arc angle a [rad]: tooth-frame (x, y) [m] and dx/da [m/rad] (the
    circle of centre (cx, cy), radius rho; smooth in a, where y(x) is not at the root)."""
    x = prof.cx + prof.rho * jnp.cos(a)
    y = prof.cy + prof.rho * jnp.sin(a)
    return x, y, -prof.rho * jnp.sin(a)


def flank_nodes(pair: GearPair, which: str, prof: ToothProfile, s):
    """The flank at roll distance s [m]: tooth-frame x, half-thickness y with the tip
    relief, and dx/ds (dr/ds = s / r, dpsi/ds = -s^2 / (r_b r^2)); smooth in s, where y(x)
    is not at the base circle (x - x_b ~ s^2)."""
    rb = prof.r_base
    x, y, _, psi = involute_point(pair, which, s)
    r = jnp.sqrt(rb**2 + s**2)
    dx = s / r * jnp.cos(psi) + jnp.sin(psi) * s**2 / (rb * r)
    return x, y - relief(pair, x, prof.x_tip, prof.relief_depth), dx


def roll_at(pair: GearPair, which: str, prof: ToothProfile, x, iterations: int = 4):
    """Roll distance s [m] of the involute point at tooth-frame height x [m] (clipped to the
    flank, [s0, s_tip]): Newton in u = s^2, where x(u) has a finite non-zero slope down to
    the base circle (dx/du = cos psi / (2 r) + s sin psi / (2 r_b r)), from the sampled
    outline's guess; quadratic, 4 steps from a guess within 1e-3 reach round-off."""
    rb = prof.r_base
    x = jnp.clip(x, prof.x_inv[0], prof.x_inv[-1])
    u = jnp.interp(x, prof.x_inv, prof.s_inv) ** 2
    for _ in range(iterations):
        s = jnp.sqrt(jnp.maximum(u, 1e-30))         # a finite gradient at the base circle
        xs, _, _, psi = involute_point(pair, which, s)
        r = jnp.sqrt(rb**2 + u)
        du = jnp.cos(psi) / (2.0 * r) + s * jnp.sin(psi) / (2.0 * rb * r)
        u = jnp.clip(u - (xs - x) / du, prof.s0**2, prof.s_tip**2)
    return jnp.sqrt(jnp.maximum(u, 1e-30))
