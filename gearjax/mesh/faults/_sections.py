"""A faulted tooth's strips and a pair's stiffness over them: `fault_tables` (per axial strip,
the intact and recessed parts' weights in contact, their sections' compliances, cracked or
recessed, and the kept-contact deviation: the paper's slices, Secs. 2.2-2.5), the healthy
compliances on the same grid, and the per-strip stiffness and stiffness x deviation of a
pair at its strips' path positions (`_pair_strips`).
"""
from __future__ import annotations

from typing import Optional, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp

from ... import _checks
from ..geometry import GearPair
from ..stiffness import GMSOptions, contact_radii, hertz_stiffness_per_width
from ._cuts import (_above_fraction, _cell_fraction, _compliance, _cut_edges, _lam_at, _normal_gap_circle,
                    _normal_gap_line, _wheel_geometry)
from ._group import _beam_width_compliance, _through_bgu_compliance
from ._specs import WHEELS


def _check_sizes(n_per_mesh, n_f, n_strips):
    _checks.integer("n_per_mesh", n_per_mesh, 8, 1_000_000)
    _checks.integer("n_fine", n_f, 65, 100_001)
    _checks.integer("n_strips", n_strips, 1, 10_000)


def _strip_overlap(z_lo, z_hi, a, b):
    """Fraction of each strip [z_lo, z_hi] inside [a, b] (continuous in a, b)."""
    return jnp.clip((jnp.minimum(z_hi, b) - jnp.maximum(z_lo, a)) / (z_hi - z_lo), 0.0, 1.0)


class FaultTables(eqx.Module):
    """A faulted tooth's strips on the fine profile grid lam (n_f,): for each of the
    n_s axial strips (centres z [m], width dz [m]) two parts, intact and recessed
    (index 0, 1): weight w (2, n_s, n_f) (the part's share of the strip times the
    fraction in contact), compliance per unit width c (2, n_s, n_f) [m/N * m] of this
    wheel's tooth (Eqs. 8-11 on the part's section), and deviation e (2, n_s, n_f) [m]
    (kept-contact recess, negative)."""

    w: jnp.ndarray
    c: jnp.ndarray
    e: jnp.ndarray
    z: jnp.ndarray
    dz: jnp.ndarray


def fault_tables(pair: GearPair, faults: Sequence, which: str, options: GMSOptions, n_f: int = 1025,
                 n_strips: int = 60) -> FaultTables:
    """The strips of one faulted tooth of wheel `which` (all `faults` on that tooth).

    Traceable in the fault sizes (the configs' floats may be replaced by tracers through
    `jax.tree_util`-free closures: see `faulty_gms_at(..., sizes=...)`)."""
    geo = _wheel_geometry(pair, which, options, n_f)
    prof, x_c, r_c = geo["prof"], geo["x"], geo["r"]
    W = pair.width
    edges = jnp.linspace(0.0, 1.0, n_strips + 1) * W
    z_lo, z_hi = edges[:-1], edges[1:]
    z_mid = 0.5 * (z_lo + z_hi)
    lost = jnp.zeros((n_strips, n_f))          # fraction of each strip/cell out of contact (intact part)
    rec_frac = jnp.zeros((n_strips, 1))         # share of each strip under the recess
    rec_lost = jnp.zeros((1, n_f))              # recess: fraction of cells out of contact
    rec_dev = jnp.zeros((1, n_f))
    y_front = None
    crack = None
    beam_cut = None
    bgu_edges = None
    x_first, x_tip = geo["x_first"], geo["x_tip"]
    span = x_tip - x_first
    for f in faults:
        if f.kind == "missing":
            lost = jnp.ones_like(lost)
        elif f.kind == "breakage":
            h, e = f.height_mm * 1e-3, f.extent_mm * 1e-3

            def z_cut_at(x, h=h, e=e):
                """Width cut off at tooth height x [m] (0 below the chip edge x_tip - h)."""
                return jnp.clip(e * (x - (x_tip - h)) / h, 0.0, e)
            if f.model == "beam":
                beam_cut = z_cut_at
            else:
                # slices z < z_cut(x_c) are truncated below the contact point
                cut = jnp.clip((z_cut_at(x_c)[None, :] - z_lo[:, None]) / (z_hi - z_lo)[:, None], 0.0, 1.0)
                lost = 1.0 - (1.0 - lost) * (1.0 - cut)
            if not (isinstance(f.tip_loss_mm, (int, float)) and f.tip_loss_mm == 0):
                tip = _above_fraction(geo, which, x_tip - f.tip_loss_mm * 1e-3)
                lost = 1.0 - (1.0 - lost) * (1.0 - tip[None, :])
        elif f.kind in ("spall", "destruction"):
            xs = x_first + f.start * span
            xe = x_first + f.end * span
            ys, ye = jnp.interp(xs, prof.x, prof.y), jnp.interp(xe, prof.x, prof.y)
            if f.kind == "spall":
                c = jnp.sqrt((xe - xs) ** 2 + (ye - ys) ** 2)
                d = f.depth_coef if f.depth_coef is not None else 2.0 * f.depth_um * 1e-6 / c
                R = c * (d + 1.0 / d) / 4.0
                nx, ny = jnp.abs(ys - ye) / c, (xe - xs) / c          # outward normal of the chord
                b = jnp.sqrt(jnp.maximum(R**2 - c**2 / 4.0, 0.0))
                xm, ym = 0.5 * (xs + xe) + b * nx, 0.5 * (ys + ye) + b * ny

                def cut_y(x, xm=xm, ym=ym, R=R, xs=xs, xe=xe):
                    arc = ym - jnp.sqrt(jnp.maximum(R**2 - (x - xm) ** 2, 1e-30))   # > 0: finite gradient outside the arc
                    return jnp.where((x > xs) & (x < xe), arc, jnp.inf)
            else:
                def cut_y(x, xs=xs, xe=xe, ys=ys, ye=ye):
                    line = ys + (ye - ys) * (x - xs) / (xe - xs)
                    return jnp.where((x > xs) & (x < xe), line, jnp.inf)

            def y_front(x, y, cut_y=cut_y):
                """The loaded flank's half-thickness at x [m], y the healthy one there."""
                return jnp.minimum(y, cut_y(x))

            rec_frac = (jnp.ones((n_strips, 1)) if f.band_mm is None else
                        _strip_overlap(z_lo, z_hi, f.band_mm[0] * 1e-3, f.band_mm[1] * 1e-3)[:, None])
            # recess depth at the contact along the flank's inward normal (the line of action)
            y_h = jnp.interp(x_c, prof.x, prof.y)
            d_y = jnp.maximum(y_h - y_front(x_c, y_h), 0.0)
            phi = jnp.arctan(-jnp.gradient(y_h, x_c))        # the flank's angle to the tooth axis
            if f.kind == "spall":
                d_n = _normal_gap_circle(x_c, y_h, phi, xm, ym, R, d_y)
            else:
                d_n = _normal_gap_line(phi, jnp.arctan((ye - ys) / (xe - xs)), d_y)
            if f.contact == "lost":
                lo, hi = _lam_at(geo, which, xs), _lam_at(geo, which, xe)
                rec_lost = _cell_fraction(geo["lam"], lo, hi)[None, :]
            elif f.contact == "kept":
                rec_dev = -d_n[None, :]
            else:                                # "bgu": its displacement is whole-mesh (faulty_gms_at)
                bgu_edges = (f.start, f.end)
        elif f.kind == "crack":
            q0 = f.depth_mm * 1e-3
            q1 = q0 if f.depth_end_mm is None else f.depth_end_mm * 1e-3
            crack = (q0 + (q1 - q0) * z_mid / W, jnp.deg2rad(f.angle_deg))
    # --- sections: intact (maybe cracked) and recessed (maybe cracked), per strip
    x_b = prof.x_base
    h_c = jnp.interp(x_b, prof.x, prof.y)

    width = None if beam_cut is None else (lambda x: 1.0 - beam_cut(x) / W)

    def comp_for(q, v, recessed):
        yf = y_front if (recessed and y_front is not None) else (lambda x, y: y)
        if q is None:
            if not recessed or y_front is None:
                return _compliance(pair, which, r_c, options, width=width)
            return _compliance(pair, which, r_c, options, thickness=lambda x, y: y + yf(x, y), width=width)
        h_q = h_c - q * jnp.sin(v)
        g_c = x_b + q * jnp.cos(v)

        def thick(x, y):
            # cracked between the crack's start (the base circle) and its tip's height only:
            # below x_b (the fillet) the loaded side is intact, so depth -> 0 is the healthy tooth
            front = jnp.where((x >= x_b) & (x <= g_c), jnp.minimum(yf(x, y), h_q), yf(x, y))
            return y + front
        return _compliance(pair, which, r_c, options, thickness=thick, split=g_c, width=width)

    if crack is None:
        c0 = jnp.broadcast_to(comp_for(None, None, False), (n_strips, n_f))
        c1 = jnp.broadcast_to(comp_for(None, None, True), (n_strips, n_f))
    else:
        qs, v = crack
        c0 = jax.vmap(lambda q: comp_for(q, v, False))(qs)
        c1 = jax.vmap(lambda q: comp_for(q, v, True))(qs) if y_front is not None else c0
    if bgu_edges is not None:
        def thick(x, y):
            return y + y_front(x, y)

        def centroid(x, y):
            return 0.5 * (y_front(x, y) - y)
        cut = _cut_edges(pair, which, bgu_edges[0], bgu_edges[1], options, n_f)
        c1 = jnp.broadcast_to(_through_bgu_compliance(pair, which, options, cut, thick, centroid), (n_strips, n_f))
    if beam_cut is not None:
        extra = _beam_width_compliance(pair, which, options, geo, beam_cut)
        c0, c1 = c0 + extra, c1 + extra
    keep = 1.0 - lost
    w0 = (1.0 - rec_frac) * keep
    w1 = rec_frac * keep * (1.0 - rec_lost)
    w = jnp.stack([w0, w1])
    c = jnp.stack([c0, c1])
    e = jnp.stack([jnp.zeros((n_strips, n_f)), jnp.broadcast_to(rec_dev, (n_strips, n_f))])
    return FaultTables(w=w, c=c, e=e, z=z_mid, dz=z_hi - z_lo)


def _healthy_compliances(pair, options, n_fine):
    """The fine profile grid lam (n_fine,) and each wheel's healthy tooth compliance per
    unit width on it (Eqs. 8-11) [m/N * m]."""
    lam_grid = jnp.linspace(0.0, 1.0, n_fine)
    r_p, r_g = contact_radii(pair, lam_grid, options.path)
    return lam_grid, {w: _compliance(pair, w, r_p if w == "pinion" else r_g, options) for w in WHEELS}


def _interp_rows(lam_q, lam, table):
    """table (..., n_f) sampled on lam, at lam_q (P, ...) broadcasting over the strips."""
    return jnp.interp(lam_q, lam, table)


def _pair_strips(pair, options, lam_grid, c_h, tp: Optional[FaultTables], tg: Optional[FaultTables],
                 lam_s):
    """Per-strip stiffness [N/m per m] and stiffness x deviation of a pair whose strips
    sit at lam_s (..., n_s): faulted (weights, sections) and the healthy reference."""
    kh = 1.0 / hertz_stiffness_per_width(pair)
    inside = (lam_s >= 0.0) & (lam_s <= 1.0)
    lc = jnp.clip(lam_s, 0.0, 1.0)
    cph = jnp.interp(lc, lam_grid, c_h["pinion"])
    cgh = jnp.interp(lc, lam_grid, c_h["gear"])
    k_healthy = jnp.where(inside, 1.0 / (kh + cph + cgh), 0.0)

    def parts(t, name):
        if t is None:
            return [(1.0, c_h[name] if name == "pinion" else c_h["gear"], 0.0)], True

        def at(tab):   # tab (n_s, n_f) -> (..., n_s)
            return jax.vmap(lambda row, l: jnp.interp(l, lam_grid, row), in_axes=(0, -1), out_axes=-1)(tab, lc)
        return [(at(t.w[i]), at(t.c[i]), at(t.e[i])) for i in range(2)], False

    pp, p_healthy = parts(tp, "pinion")
    gp, g_healthy = parts(tg, "gear")
    k = 0.0
    ke = 0.0
    for wp, cp_, ep in pp:
        for wg, cg_, eg in gp:
            cpv = cph if p_healthy else cp_
            cgv = cgh if g_healthy else cg_
            kk = wp * wg / (kh + cpv + cgv)
            k = k + kk
            ke = ke + kk * (ep + eg)
    k = jnp.where(inside, k, 0.0)
    ke = jnp.where(inside, ke, 0.0)
    return k, ke, k_healthy


def _rows(t: Optional[FaultTables], idx):
    if t is None:
        return None
    return FaultTables(w=t.w[:, idx], c=t.c[:, idx], e=t.e[:, idx], z=t.z[idx], dz=t.dz[idx])
