"""Root crack (gearjax.mesh.faults.RootCrack): the cracked section's bending, shear and
axial compliances against an independent quadrature, and the crack's limits.

The section (Wu, Zuo & Parey 2008, J. Sound Vib. 317:608-624, as gearjax implements it,
`faults.fault_tables`): a straight crack from the loaded flank at the base circle (tooth
height x_b, half-thickness h_c) at angle v to the centre line, depth q; the loaded side's
half-thickness is h_q = h_c - q sin v from the crack's start x_b up to the crack tip's
height g_c = x_b + q cos v (min(y(x), h_q): the flank where it is already thinner), the
healthy y(x) below x_b (the fillet: Wu et al.'s tooth begins at the base circle) and above
g_c, so depth -> 0 is the healthy tooth. Per unit width, with t(x) the
section's thickness, the force at angle a1 to the tooth normal at the contact point
(x_c, y_c) (paper Eqs. 8-10; Wu et al. Eqs. 4-6):

    bending  int (cos a1 (x_c - x) - sin a1 y_c)^2 / (E t^3 / 12) dx
    shear    1.2 cos^2 a1 / G  int dx / t
    axial    sin^2 a1 / E      int dx / t        (x from x_root to x_c).

Everything below is written again here, not taken from gearjax: the tooth outline (the
involute psi(r) = pi / (2 z) + inv(alpha_t) - inv(alpha_r), the root fillet as the circle
tangent to the root circle on the tooth-space centre line through the involute's start on
the base circle, the parabolic tip relief with its depth convention), the cracked
section, and the integrals, by `scipy.integrate.quad` in the outline's own parameters
(arc angle on the fillet, roll distance on the involute: smooth pieces, split at every
kink). Only the gear's data (`GearPair`: radii, tooth count, moduli, relief) and the
contact radii (`contact_radii`, where the load sits) come from gearjax.
"""
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from gearjax.mesh import faults as F
from gearjax.mesh.profile import tooth_profile
from gearjax.mesh.stiffness import contact_radii, slice_compliances
from gearjax.presets import get_preset, gms_options_for

PRESET = "bgu_spur_17_38"
N_F = 9                     # contact positions lam = 0, 1/8, ..., 1 (gear: 0 = its tip)
DEPTHS_MM = (0.5, 1.5, 2.5)
ANGLES_DEG = (30.0, 45.0, 70.0)
TERMS = ("bending", "shear", "axial")


def _inv(a):
    return math.tan(a) - a


class _Tooth:
    """One wheel's tooth outline and the cracked section's compliances by quad."""

    def __init__(self, pair, which, load_angle):
        w = pair.wheel(which)
        self.z, self.rb, self.rf, self.ra = float(w.z), float(w.r_base), float(w.r_root), float(w.r_tip)
        assert self.rf < self.rb            # the preset's teeth have a fillet below the base circle
        self.at, self.E, self.G = float(pair.alpha_t), float(pair.E), float(pair.G)
        self.load_angle = load_angle
        self.psi_b = math.pi / (2 * self.z) + _inv(self.at)
        self.s_tip = math.sqrt(self.ra**2 - self.rb**2)
        self.x_tip = self._inv_xy(self.s_tip)[0]
        # parabolic relief depth * t^2, t = (x - (x_tip - L)) / L; the "bgu" convention
        # measures the depth from the relief's edge: removal = depth - (y_edge - y_tip)
        self.L, depth = float(pair.relief_length), float(pair.relief_depth)
        y_edge = self._inv_xy(self.s_of_x(self.x_tip - self.L))[1]
        bgu = depth - (y_edge - self._inv_xy(self.s_tip)[1])
        self.removal = float(pair.relief_on) * (bgu if float(pair.relief_bgu) > 0.5 else depth)
        # fillet: centre C on the tooth-space centre line (polar angle gam = pi / z) at
        # rf + rho, |C - B| = rho with B = rb (cos psi_b, sin psi_b):
        # (rf + rho)^2 - 2 (rf + rho) rb cos(gam - psi_b) + rb^2 = rho^2
        gam = math.pi / self.z
        c = math.cos(gam - self.psi_b)
        self.rho = (2 * self.rf * self.rb * c - self.rf**2 - self.rb**2) / (2 * (self.rf - self.rb * c))
        self.C = ((self.rf + self.rho) * math.cos(gam), (self.rf + self.rho) * math.sin(gam))
        self.B = (self.rb * math.cos(self.psi_b), self.rb * math.sin(self.psi_b))
        aT = math.atan2(self.rf * math.sin(gam) - self.C[1], self.rf * math.cos(gam) - self.C[0])
        aB = math.atan2(self.B[1] - self.C[1], self.B[0] - self.C[0])
        self.arc = (aT, aT + (aB - aT + math.pi) % (2 * math.pi) - math.pi)      # the short way T -> B
        self.x_root = self.rf * math.cos(gam)

    # the involute at roll distance s: (x, y) unrelieved, and dx/ds
    def _inv_xy(self, s):
        r = math.hypot(self.rb, s)
        psi = self.psi_b - (s / self.rb - math.atan2(s, self.rb))
        return r * math.cos(psi), r * math.sin(psi)

    def _inv_dx(self, s):
        r = math.hypot(self.rb, s)
        psi = self.psi_b - (s / self.rb - math.atan2(s, self.rb))
        # dr/ds = s / r, dpsi/ds = -(1/rb - rb/r^2) = -s^2 / (rb r^2)
        return s / r * math.cos(psi) + r * math.sin(psi) * s * s / (self.rb * r * r)

    def s_of_x(self, x):
        return brentq(lambda s: self._inv_xy(s)[0] - x, 0.0, self.s_tip, xtol=1e-15, rtol=1e-15)

    def relief(self, x):
        t = min(max((x - (self.x_tip - self.L)) / self.L, 0.0), 1.0)
        return self.removal * t * t

    def flank(self, s):
        x, y = self._inv_xy(s)
        return x, y - self.relief(x)

    def compliances(self, r_c, q=0.0, v=0.0):
        """(bending, shear, axial) per unit width [m/N * m] at contact radius r_c, crack depth
        q [m] at angle v [rad] (q = 0: the healthy tooth)."""
        s_c = math.sqrt(r_c**2 - self.rb**2)
        xc, yc = self.flank(s_c)
        if self.load_angle == "pressure":
            a1 = self.at
        else:                                   # "local": the profile angle minus psi at the contact
            r = math.hypot(self.rb, s_c)
            a1 = math.atan2(s_c, self.rb) - (self.psi_b - (s_c / self.rb - math.atan2(s_c, self.rb)))
            assert abs(r - r_c) < 1e-12
        ca, sa = math.cos(a1), math.sin(a1)
        cracked = q > 0.0
        h_q = self.B[1] - q * math.sin(v)
        g_c = self.B[0] + q * math.cos(v)

        def t_of(x, y):
            front = min(y, h_q) if (cracked and self.B[0] <= x <= g_c) else y
            return y + front

        def pieces(kernel):
            cx, cy = self.C
            tot = quad(lambda a: kernel(cx + self.rho * math.cos(a), cy + self.rho * math.sin(a))
                       * (-self.rho * math.sin(a)), *self.arc, epsabs=0.0, epsrel=1e-13, limit=200)[0]
            cuts = []
            if cracked:
                s_g = self.s_of_x(g_c) if g_c < xc else s_c
                if self.flank(s_g)[1] < h_q:     # the flank gets thinner than h_q below g_c
                    cuts.append(brentq(lambda s: self.flank(s)[1] - h_q, 0.0, s_g, xtol=1e-15, rtol=1e-15))
                cuts.append(s_g)
            if self.x_tip - self.L < xc:
                cuts.append(self.s_of_x(self.x_tip - self.L))
            edges = [0.0] + sorted(c for c in cuts if 0.0 < c < s_c) + [s_c]
            for lo, hi in zip(edges[:-1], edges[1:]):
                tot += quad(lambda s: kernel(*self.flank(s)) * self._inv_dx(s), lo, hi, epsabs=0.0, epsrel=1e-13,
                            limit=200)[0]
            return tot

        bend = pieces(lambda x, y: (ca * (xc - x) - sa * yc) ** 2 / (self.E * t_of(x, y) ** 3 / 12.0))
        inv_area = pieces(lambda x, y: 1.0 / t_of(x, y))
        return {"bending": bend, "shear": 1.2 * ca**2 * inv_area / self.G, "axial": sa**2 * inv_area / self.E}


@functools.lru_cache(maxsize=None)
def _setup(which):
    cfg, opts = get_preset(PRESET), gms_options_for(PRESET)
    pair = cfg.to_runtime()
    lam = jnp.linspace(0.0, 1.0, N_F)
    r_p, r_g = contact_radii(pair, lam, opts.path)
    r_c = r_p if which == "pinion" else r_g
    nominal = F.RootCrack(wheel=which, depth_mm=1.0, angle_deg=45.0)
    healthy = {k: np.asarray(v) for k, v in slice_compliances(pair, which, r_c, opts.load_angle).items()}

    @jax.jit
    def production(q_mm, v_deg):
        """The production's cracked tooth: (fault_tables' compliance [m/N * m] per strip minus
        the healthy fillet term, the bending + shear + axial it used) and, per term, the
        production quadrature (`slice_compliances`) of the section written here."""
        f = F.with_sizes(nominal, depth_mm=q_mm, angle_deg=v_deg)
        t = F.fault_tables(pair, [f], which, opts, n_f=N_F, n_strips=1)
        total = t.c[0, 0] - healthy["fillet"]
        prof = tooth_profile(pair, which)
        q, v = q_mm * 1e-3, jnp.deg2rad(v_deg)
        h_q = jnp.interp(prof.x_base, prof.x, prof.y) - q * jnp.sin(v)
        g_c = prof.x_base + q * jnp.cos(v)

        def thick(x, y):
            return y + jnp.where((x >= prof.x_base) & (x <= g_c), jnp.minimum(y, h_q), y)
        terms = slice_compliances(pair, which, r_c, opts.load_angle, thickness=thick, split=g_c)
        return total, {k: terms[k] for k in TERMS}
    return pair, opts, np.asarray(r_c), healthy, production, _Tooth(pair, which, opts.load_angle)


# Achieved (9 contact positions x (9 crack cases on the gear, 3 on the pinion, the 1e-6 mm
# crack and the healthy tooth)): the production against quad of the exact outline, worst
# |relative| difference per term, 2.0e-15 .. 1.9e-14 (gear and pinion, below and on the
# relief; docs/faults.md, "Root crack: an independent check"). The production integrates in
# the outline's own parameters (`gearjax.mesh.profile.fillet_nodes`, `flank_nodes`), on
# panels split at the base circle, the relief's edge and the crack tip, as quad does here.
# The assertion is 1e-6, the floor of what a test may assert (other CPUs round
# differently), not the achieved figure. (Before: the production integrated along x a
# 208-point piecewise-linear outline, 1.2e-5 .. 3.8e-4 off.)
TOL = 1e-6


def _zone(tooth, r_c):
    return "relief" if tooth.flank(math.sqrt(r_c**2 - tooth.rb**2))[0] > tooth.x_tip - tooth.L else "flank"


@pytest.mark.parametrize("which", ["gear", "pinion"])
def test_cracked_section_against_independent_quadrature(which):
    """Per term and contact position, the production's quadrature against quad, for 3
    depths x 3 angles on the gear (3 depth/angle pairs on the pinion), a 1e-6 mm crack and
    the healthy tooth; the
    section gearjax.mesh.faults builds (its total, bending + shear + axial) is the one written here."""
    pair, opts, r_c, healthy, production, tooth = _setup(which)
    cases = ([(q, v) for q in DEPTHS_MM for v in ANGLES_DEG] if which == "gear" else
             list(zip(DEPTHS_MM, ANGLES_DEG[::-1])))
    zones = [_zone(tooth, r) for r in r_c]
    assert zones.count("relief") == 2 and zones.count("flank") == N_F - 2      # the last 1 mm below the tip: 2 of 9
    worst = {}
    # q = 0: the healthy tooth; q = 1e-6 mm: the as-implemented section's q -> 0+ limit
    for q_mm, v_deg in [(0.0, 0.0), (1e-6, 45.0)] + cases:
        if q_mm == 0.0:
            prod = {k: healthy[k] for k in TERMS}
            total = sum(prod.values())
        else:
            total, prod = production(q_mm, v_deg)
            total, prod = np.asarray(total), {k: np.asarray(v) for k, v in prod.items()}
        for j, r in enumerate(r_c):
            ref = tooth.compliances(float(r), q_mm * 1e-3, math.radians(v_deg))
            for k in TERMS:
                e = abs(prod[k][j] / ref[k] - 1.0)
                worst[(zones[j], k)] = max(worst.get((zones[j], k), 0.0), e)
                assert e < TOL, (which, zones[j], q_mm, v_deg, j, k, prod[k][j], ref[k])
            # gearjax.mesh.faults' own section: the same total as the section written here, to the
            # production quadrature's round-off (the same panels, the same nodes)
            np.testing.assert_allclose(total[j], sum(prod[k][j] for k in TERMS), rtol=1e-9)
    print(which, {f"{z}/{k}": f"{e:.2e}" for (z, k), e in sorted(worst.items())})


def test_crack_compliance_grows_monotonically_with_depth():
    """The cracked tooth's compliance grows with the depth at every contact position, in
    the production and in the independent quadrature alike (a deeper crack: a thinner
    loaded side over a longer height), and the two changes agree."""
    pair, opts, r_c, healthy, production, tooth = _setup("gear")
    depths = (0.25, 0.5, 1.0, 1.5, 2.0, 2.5)
    prod = np.array([np.asarray(production(q, 45.0)[0]) for q in depths])
    ref = np.array([[sum(tooth.compliances(float(r), q * 1e-3, math.radians(45.0)).values()) for r in r_c]
                    for q in depths])
    assert np.all(np.diff(prod, axis=0) > 0) and np.all(np.diff(ref, axis=0) > 0)
    # the growth from 0.25 mm to 2.5 mm at 45 deg: 38-59 % of the 0.25 mm compliance; the
    # two agree to round-off (the terms above: 1e-14): asserted at the 1e-6 floor
    grow_p, grow_r = prod[-1] - prod[0], ref[-1] - ref[0]
    np.testing.assert_allclose(grow_p, grow_r, rtol=1e-6)


@pytest.mark.parametrize("which", ["gear", "pinion"])
def test_crack_depth_to_zero_is_the_healthy_tooth(which):
    """Depth -> 0: the cracked tooth is the healthy one (the production at 1e-6 mm against its
    own healthy tooth; the difference is O(q) = 1e-9 relative, plus round-off)."""
    pair, opts, r_c, healthy, production, tooth = _setup(which)
    total = np.asarray(production(1e-6, 45.0)[0])
    np.testing.assert_allclose(total, sum(healthy[k] for k in TERMS), rtol=1e-6)
