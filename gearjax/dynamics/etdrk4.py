"""Time integration of the gear-train model (paper Eq. 1) with diffrax.

The system is split as y' = L y + N(t, y), y = [x, v]:
- L = [[0, I], [-M^-1 K_mean, -M^-1 C]] holds the cycle-averaged stiffness and the
  damping. It is integrated exactly (matrix exponentials, computed once and shared by
  a batch), so the stiff modes (tilts at 69.6 kHz in the reference rig, ~270 kHz with
  disc inertias) set no stability limit;
- N holds what varies: the brake load (and, about the rigid rotation, which is how the
  state is carried, the inertia of a speed profile's acceleration; the motor drive cancels
  there), and the mesh force's departure from its mean, -h0 (F_c - k_mean delta) with
  F_c = k_m(tau) (delta + e) (optionally clipped at 0: contact loss), the phase tau following the pinion's
  rotation state.

`ETDRK4` is a diffrax solver (Cox & Matthews 2002, "Exponential time differencing for
stiff systems", J. Comput. Phys. 176: fourth-order exponential Runge-Kutta; its stiff order
is 2, Hochbruck & Ostermann 2005, which is what tests/test_dynamics.py measures on a
time-varying GMS), with the phi-functions from one augmented matrix exponential (Al-Mohy &
Higham 2011, Thm. 2.1). The state is carried about the rigid rotation (`integrate`).
Fixed steps aligned with the output sampling (`StepTo`) keep gradients exact (the
`ConstantStepSize` + `SaveAt(ts)` combination, whose reverse-mode gradients are not,
is avoided: docs/performance.md).
"""
from __future__ import annotations

import math
from typing import Callable, ClassVar, Optional

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from .assembly import System
from .ode import OdeModel

__all__ = ["ETDRK4", "ETDMatrices", "etd_matrices", "modal_etd_matrices", "integrate"]


class ETDMatrices(eqx.Module):
    """Constant propagators of the linear part for the step h [s] (shared by a batch)."""

    h: float = eqx.field(static=True)   # the step the propagators are exact for [s]
    E: jnp.ndarray      # e^{Lh} (2n, 2n)
    E2: jnp.ndarray     # e^{Lh/2}
    Q: jnp.ndarray      # (h/2) phi1(Lh/2) restricted to forces: (2n, n), includes M^-1
    f1: jnp.ndarray     # h (phi1 - 3 phi2 + 4 phi3), on forces (2n, n)
    f2: jnp.ndarray     # 2 h (phi2 - 2 phi3)
    f3: jnp.ndarray     # h (4 phi3 - phi2)


def linear_operator(system: System):
    """L = [[0, I], [-M^-1 K_mean, -M^-1 C]]."""
    n = system.n
    Mi = 1.0 / system.mass
    top = jnp.concatenate([jnp.zeros((n, n)), jnp.eye(n)], axis=1)
    bot = jnp.concatenate([-Mi[:, None] * system.K_mean(), -Mi[:, None] * system.C], axis=1)
    return jnp.concatenate([top, bot], axis=0)


_PADE13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
           129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
           40840800.0, 960960.0, 16380.0, 182.0, 1.0)
_THETA13 = 5.371920351148152


def n_squarings(A) -> int:
    """Squarings for the [13/13] Pade scaling-and-squaring of a CONCRETE matrix A (or of
    its 1-norm, given as a scalar) (Higham 2005, theta_13), plus a margin of 2."""
    import numpy as np

    A = np.asarray(A)
    norm = float(A) if A.ndim == 0 else float(np.max(np.sum(np.abs(A), axis=0)))
    return max(0, int(np.ceil(np.log2(max(norm, 1e-300) / _THETA13)))) + 2


def expm_static(A, squarings: int):
    """Matrix exponential by [13/13] Pade with a STATIC number of squarings (Higham 2005).

    Unlike a data-dependent squaring count, every operation is differentiable, so
    reverse-mode gradients through the propagators are exact (jax.scipy.linalg.expm's
    are not on these matrices: docs/performance.md)."""
    b = _PADE13
    A = A / (2.0 ** squarings)
    n = A.shape[0]
    I = jnp.eye(n)
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * I)
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * I
    R = jnp.linalg.solve(V - U, V + U)
    for _ in range(squarings):
        R = R @ R
    return R


def _augmented(Z, k):
    m = Z.shape[0]
    big = jnp.zeros(((k + 1) * m, (k + 1) * m))
    big = big.at[:m, :m].set(Z)
    for j in range(k):
        big = big.at[j * m:(j + 1) * m, (j + 1) * m:(j + 2) * m].set(jnp.eye(m))
    return big


def _phis(Z, k, squarings=None):
    """e^Z and phi_1..phi_k(Z) from one augmented exponential (Al-Mohy & Higham 2011)."""
    m = Z.shape[0]
    big = _augmented(Z, k)
    if squarings is None:
        squarings = n_squarings(big)
    F = expm_static(big, squarings)
    return [F[:m, j * m:(j + 1) * m] for j in range(k + 1)]


def etd_squarings(system: System, h) -> tuple:
    """Static squaring counts of `etd_matrices` for a concrete system and step h
    (a traced system falls back to 34, ample for any rig here: norms below 1e11)."""
    import numpy as np

    try:
        M = np.asarray(system.mass)
        K = np.asarray(system.K0) + sum(float(np.mean(np.asarray(m.gms))) * (
            np.outer(np.asarray(m.h0), np.asarray(m.h0)) + float(m.ez2) * np.outer(np.asarray(m.h1), np.asarray(m.h1)))
            for m in system.meshes)
        C = np.asarray(system.C)
        h = float(h)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return 34, 34
    n = M.shape[0]
    L = np.block([[np.zeros((n, n)), np.eye(n)], [-K / M[:, None], -C / M[:, None]]])
    # the augmented matrix's 1-norm is max(||L h||_1, 1)
    return n_squarings(np.abs(L * h).sum(0).max() + 1.0), n_squarings(np.abs(L * h / 2).sum(0).max() + 1.0)


def _cmul(a, b):
    """(re, im) pairs of real arrays: a b (complex arithmetic on real arrays, which XLA
    vectorises; its complex128 elementwise code is scalar on CPU)."""
    return a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0]


def _horner(z, coefs):
    """sum_j coefs[j] z^j by Horner's rule for z = (re, im) (one multiply-add per term)."""
    acc = (jnp.full_like(z[0], coefs[-1]), jnp.zeros_like(z[0]))
    for c in coefs[-2::-1]:
        acc = _cmul(acc, z)
        acc = (acc[0] + c, acc[1])
    return acc


def _phi_scalar(z, k):
    """phi_k(z) for complex z = (re, im) of real arrays: the series sum_j z^j / (j + k)! for
    |z| < 0.5 (18 terms: the first left out is below 1e-21 of phi_k(0) = 1/k!), the closed
    form (e^z - sum_{j<k} z^j / j!) / z^k otherwise (the phi functions of exponential integrators)."""
    x, y = z
    small = x * x + y * y < 0.25
    zs = (jnp.where(small, x, 0.0), jnp.where(small, y, 0.0))
    series = _horner(zs, [1.0 / math.factorial(j + k) for j in range(18)])
    zb = (jnp.where(small, 1.0, x), jnp.where(small, 0.0, y))
    ex = jnp.exp(zb[0])
    u, v = ex * jnp.cos(zb[1]), ex * jnp.sin(zb[1])
    if k:
        p = _horner(zb, [1.0 / math.factorial(j) for j in range(k)])
        u, v = u - p[0], v - p[1]
        n2 = zb[0] * zb[0] + zb[1] * zb[1]
        for _ in range(k):                    # / z, k times
            u, v = (u * zb[0] + v * zb[1]) / n2, (v * zb[0] - u * zb[1]) / n2
    return jnp.where(small, series[0], u), jnp.where(small, series[1], v)


def _block_fn(w, c, h, k):
    """phi_k(B h) of the modal blocks B = [[0, 1], [-w^2, -c]] as four (n,) arrays
    (qq, qp, pq, pp), from the two eigenvalues l1,2 = (-c +- sqrt(c^2 - 4 w^2)) / 2 by
    Sylvester's formula (distinct roots): f(B) = a B + b I, a = (f1 - f2) / (l1 - l2),
    b = (l1 f2 - l2 f1) / (l1 - l2). An underdamped mode (complex roots, l2 = conj l1, f2 =
    conj f1): a = 2 Im f1 / s, b = Re f1 + c a / 2 (s = sqrt(4 w^2 - c^2)); an overdamped one
    (real roots): a = (f1 - f2) / s, b = (l1 f2 - l2 f1) / s (s = sqrt(c^2 - 4 w^2))."""
    D = c**2 - 4.0 * w**2
    over = D > 0
    s = jnp.sqrt(jnp.abs(D))
    l1 = jnp.where(over, 0.5 * (s - c), -0.5 * c)             # Re l1
    f1 = _phi_scalar((l1 * h, jnp.where(over, 0.0, 0.5 * s) * h), k)
    l2 = jnp.where(over, -0.5 * (c + s), 0.0)                 # the second real root (overdamped)
    f2 = _phi_scalar((l2 * h, jnp.zeros_like(l2 * h)), k)[0]
    # (a consumer that reads these many times must not take them into its fusion: XLA then
    # recomputes the series per element read; the modal solver's events use a scatter-add,
    # `modal._events._place_steps`, for that reason)
    a = jnp.where(over, (f1[0] - f2) / s, 2.0 * f1[1] / s)
    b = jnp.where(over, (l1 * f2 - l2 * f1[0]) / s, (s * f1[0] + c * f1[1]) / s)
    return b, a, -a * w**2, b - a * c


def modal_etd_matrices(system: System, h) -> ETDMatrices:
    """Exact propagators from the modal decomposition (`_modal_etd_matrices`) for the step
    h [s] (a number: `ETDMatrices.h` is static). Called eagerly (e.g. by `Simulator`) it
    runs one compiled program per system layout, whatever h (cached on disk where JAX's
    compilation cache is on), instead of some sixty single operations; inlined when traced."""
    return ETDMatrices(float(h), *_modal_etd_jit(system, h))


def _modal_etd_matrices(system: System, h) -> tuple:
    """Exact propagators from the modal decomposition (C diagonal in the modes of
    (K_mean, M)): each mode is a damped oscillator whose phi-functions have closed forms,
    so there is no scaling-and-squaring round-off and the result is smooth in the
    damping (exact gradients, energy conserved to round-off)."""
    w, Phi, c = system.modal_omega, system.modal_phi, system.modal_c
    M = system.mass
    PtM = Phi.T * M[None, :]                 # Phi^T M: physical -> modal

    def state(fn):                           # modal 2x2 blocks -> physical (2n, 2n)
        qq, qp, pq, pp = fn
        top = jnp.concatenate([(Phi * qq) @ PtM, (Phi * qp) @ PtM], axis=1)
        bot = jnp.concatenate([(Phi * pq) @ PtM, (Phi * pp) @ PtM], axis=1)
        return jnp.concatenate([top, bot], axis=0)

    def force(fn, scale):                    # N = [0; M^-1 g] -> modal [0; Phi^T g]
        _, qp, _, pp = fn
        return scale * jnp.concatenate([(Phi * qp) @ Phi.T, (Phi * pp) @ Phi.T], axis=0)

    E = state(_block_fn(w, c, h, 0))
    E2 = state(_block_fn(w, c, h / 2, 0))
    p1, p2, p3 = (_block_fn(w, c, h, k) for k in (1, 2, 3))
    q1 = _block_fn(w, c, h / 2, 1)
    comb = lambda a, b, cc, s=1.0: tuple(s * (x + y + z) for x, y, z in zip(a, b, cc))
    f1 = comb(p1, tuple(-3 * v for v in p2), tuple(4 * v for v in p3))
    f2 = tuple(2 * (x - 2 * y) for x, y in zip(p2, p3))
    f3 = tuple(4 * y - x for x, y in zip(p2, p3))
    return E, E2, force(q1, 0.5 * h), force(f1, h), force(f2, h), force(f3, h)


_modal_etd_jit = jax.jit(_modal_etd_matrices)      # h traced: one program per system layout


def etd_matrices(system: System, h, squarings: Optional[tuple] = None, method: Optional[str] = None) -> ETDMatrices:
    """Propagators of ETDRK4 for the step h [s] (differentiable in the system).

    method: "modal" (default when the system carries its modal damping: exact closed
    forms per mode) or "expm" (augmented matrix exponential, any C). squarings: static
    (full, half) squaring counts of "expm"; None computes them from the (then
    necessarily concrete) system with `etd_squarings`."""
    if method is None:
        method = "modal" if system.modal_c is not None else "expm"
    if method == "modal":
        return modal_etd_matrices(system, h)
    L = linear_operator(system)
    n = system.n
    sq = etd_squarings(system, h) if squarings is None else squarings
    E, p1, p2, p3 = _phis(L * h, 3, sq[0])
    E2, q1 = _phis(L * (h / 2), 1, sq[1])
    Mi = 1.0 / system.mass
    force = lambda A: A[:, n:] * Mi[None, :]       # N = [0; M^-1 g]
    return ETDMatrices(h=float(h), E=E, E2=E2, Q=force(0.5 * h * q1), f1=force(h * (p1 - 3 * p2 + 4 * p3)),
                       f2=force(2 * h * (p2 - 2 * p3)), f3=force(h * (4 * p3 - p2)))


class ETDRK4(diffrax.AbstractSolver):
    """Fourth-order exponential Runge-Kutta (Cox & Matthews 2002) for y' = L y + N(t, y).

    The term's vector field returns [0, g] (2n,), g the generalised force of N = [0; M^-1 g];
    the linear part is carried by `mats` (from `etd_matrices`, for the fixed step h).
    """

    mats: ETDMatrices
    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar[Callable[..., diffrax.LocalLinearInterpolation]] = \
        diffrax.LocalLinearInterpolation

    def order(self, terms):
        return 4

    def init(self, terms, t0, t1, y0, args):
        return None

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del solver_state, made_jump
        m = self.mats
        h = t1 - t0
        n = y0.shape[-1] // 2
        g = lambda t, y: terms.vf(t, y, args)[n:]
        gu = g(t0, y0)
        Eu = m.E2 @ y0
        a = Eu + m.Q @ gu
        ga = g(t0 + h / 2, a)
        b = Eu + m.Q @ ga
        gb = g(t0 + h / 2, b)
        c = m.E2 @ a + m.Q @ (2 * gb - gu)
        gc = g(t1, c)
        y1 = m.E @ y0 + m.f1 @ gu + m.f2 @ (ga + gb) + m.f3 @ gc
        return y1, None, dict(y0=y0, y1=y1), None, diffrax.RESULTS.successful

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)


def integrate(model: OdeModel, y0, t_start: float, fs_hz: float, n_out: int, steps_per_sample: int,
              solver=None, adjoint: Optional[diffrax.AbstractAdjoint] = None,
              mats: Optional[ETDMatrices] = None, relative: bool = False):
    """Solve from t = 0 and return the states (n_out, 2n) at t_start + k / fs_hz.

    Fixed steps h = 1 / (fs_hz * steps_per_sample) from 0 (t_start must be a whole number
    of output periods). `solver=None` uses ETDRK4 on the split system; any other
    diffrax solver integrates the full vector field on the same grid. Either carries the
    state about the rigid rotation, y - y_r(t) (`OdeModel.rigid_state`: its round-off
    then does not grow with the rotation angle); relative: return that state, else the
    absolute one. y0 is absolute. Static arguments: t_start, fs_hz, n_out, steps_per_sample
    (Python numbers).
    """
    n_lead = int(round(t_start * fs_hz))
    if abs(n_lead - t_start * fs_hz) > 1e-6:
        raise ValueError(f"t_start = {t_start} s must be a whole number of output periods 1/fs_hz")
    h = 1.0 / (fs_hz * steps_per_sample)
    n_total = (n_lead + n_out - 1) * steps_per_sample
    grid = jnp.arange(n_total + 1) * h
    t_out = grid[n_lead * steps_per_sample::steps_per_sample]
    if solver is None:
        mats = etd_matrices(model.system, h) if mats is None else mats
        if abs(mats.h / h - 1.0) > 1e-12:
            raise ValueError(f"mats were built for the step h = {mats.h:g} s, but this grid steps "
                             f"h = {h:g} s (fs_hz = {fs_hz:g} Hz, {steps_per_sample} steps per sample)")
        solver = ETDRK4(mats=mats)
        term = diffrax.ODETerm(model.g_relative)
    else:
        term = diffrax.ODETerm(model.rhs_relative)
    adjoint = diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint
    sol = diffrax.diffeqsolve(term, solver, t0=0.0, t1=grid[-1], dt0=None, y0=y0 - model.rigid_state(0.0),
                              saveat=diffrax.SaveAt(ts=t_out),
                              stepsize_controller=diffrax.StepTo(ts=grid), adjoint=adjoint,
                              max_steps=n_total + 1)
    if relative:
        return t_out, sol.ys
    return t_out, sol.ys + jax.vmap(model.rigid_state)(t_out)
