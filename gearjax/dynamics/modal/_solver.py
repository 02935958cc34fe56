"""A batched solver that does the least work per step (issue 14): modal coordinates,
exact per-mode propagators, rank-R mesh coupling, the state-independent force integrated
exactly for its sampled form, engagement jumps located inside the step, and the mesh
phase following the state.

Equations (paper Eq. 1, as `ode.OdeModel`), about the rigid rotation x = theta_m(t) r + u
(r = `System.speed_ratio`: K0 r = k_in e_pinion and h . r = 0, so the motor drive cancels)
and in the modes of the cycle-averaged system (u = Phi q, Phi^T M Phi = I, Phi^T K_mean Phi
= diag(w^2), Phi^T C Phi = diag(c)):

    q'' + c q' + w^2 q = Phi^T F_const - sum_j b0_j f_j(t) + sum_r b_r s_r(t, q)

- F_const: the brake torque (and -C w r in the "absolute" damping frame); the state is
  q~ = q - q_s, q_s = Phi^T F_const / w^2, and p = q';
- rows r (two per mesh j): b0_j = Phi^T h0_j, b1_j = Phi^T h1_j (the mesh's projection
  vectors in modal coordinates); dk_j = k_m,j(tau_j) - k_mean,j (`OdeModel.g`'s split);
- f_j = dk_j d_ref,j + e_j(tau) + e_c,j(tau): the part of the mesh force that does not
  depend on the state: the GMS variation times a reference compression d_ref (the static
  compression under the load and the mean profile-error force), the profile-error force
  e and the crowning offset e_c;
- s_2j = -dk_j (d0_j - d_ref,j), s_2j+1 = -dk_j E[z^2] d1_j: what depends on the state
  (the dynamic compression and the tilt), rank R = 2J.
- Modes with b_ri = 0 on every row are never excited and are dropped.

Mesh phase tau_j = (speed_ratio w t + phase_sign u_pinion) z_j / 2 pi. phase "state" (the
Simulator's default): at the start of every block of K samples the phase and its rate are
taken from the state and the block's tables are evaluated on that straight line; the
residual dtau (the phase's curvature within the block, ~1e-4 mesh periods) enters to
first order exactly: f(tau + dtau) = f + dtau / nu' df/ds, whose response over a step is
G(0) f(h) - G(h) f(0) + B X (integration by parts; X the response to f). phase "nominal":
the rigid rotation, exactly `Simulator(phase="nominal")`.

Step (a diffrax step = one block of K output samples, S steps h each):
1. Ahead of the sequential chain, vectorised over the block and the batch:
   - f_j at M sub-samples per step, and dk at the ETDRK4 stage times (t, t + h/2, t + h);
   - engagement jumps. A GMS table's jump cell (a pair entering or leaving: the table's
     linear interpolation ramps over one cell) is integrated exactly in f_j as two slope
     discontinuities at the cell's ends, and in the chain's dk as a jump at the cell's
     centre (same zeroth and first moments); the profile-error force jumps exactly where
     a pair engages (tau integer, J = F_pair(0)) and leaves (tau = m + eps_alpha lam_max,
     J = -F_pair(end)). Stage and sub-sample values after an event continue the function
     from before it, and the event's exact response J Gamma_0(h - sigma) (a jump) or
     A Gamma_1(h - sigma) (a kink), Gamma_k(tau) = tau^(k+1) phi_(k+1)(B tau) [0; 1], is
     added (the variation-of-constants integrals of (s - sigma)_+^k, Hochbruck &
     Ostermann 2010, Acta Numerica 19, Eq. 2.9).
2. Also ahead of the chain, for every step of the block at once: the first-order hold of
   the f_j samples, y(h) = sum_m W_m f_m (W_m from phi_1, phi_2 of the mode blocks over
   h / M: one (2n + 2R) x (M + 1) product giving the increment and its projections), and
   the steps' sums over the GMS jump cells' responses (`_macro_step`).
3. The chain, per step: ETDRK4 (Cox & Matthews 2002,
   J. Comput. Phys. 176, Eqs. 26-29) of the rank-R coupling carried out in the projected
   space: P = [b^T; b^T E(h/2); b^T E(h)] (one (3R x 2n) product) gives the compressions
   at all four stages, G1 = b^T Q b and H = b^T E(h/2) Q b (R x R) the stages' feedback,
   and y1 = E y0 + F [s_u; s_a + s_b; s_c] + X (one (2n x 3R) product) the update.

`ModalETDRK4` is a `diffrax.AbstractSolver` driven by `diffrax.diffeqsolve` with `StepTo`
on the block grid (exact reverse-mode gradients with `RecursiveCheckpointAdjoint`); the
block's output samples are part of the solver state, and are what is saved.
docs/performance.md has the measured accuracy and throughput.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, ClassVar, Optional, Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ... import _checks
from ..._interp import periodic_interp, wrap, wrap_index, wrap_int
from ..antialias import decimate_centred
from ..assembly import System, with_damping
from ..etdrk4 import _block_fn

__all__ = ["ModalSolver", "ModalETDRK4", "ModalTerm", "BatchedGMS", "fast_run_batch", "gms_jump_cells",
           "PHASES"]

#: mesh-phase models of the modal solver (module doc)
PHASES = ("state", "nominal")


# ------------------------------------------------------------------ per-mode 2 x 2 algebra
# A mode's 2 x 2 matrix is a tuple (qq, qp, pq, pp) of (n,) arrays, a vector a tuple (q, p).

def _mv(A, v):
    return (A[0] * v[0] + A[1] * v[1], A[2] * v[0] + A[3] * v[1])


def _force_col(A):
    """The force column (qp, pp) of a block function: its action on [0; 1]."""
    return (A[1], A[3])


def _gamma(w, c, tau, order: int = 0):
    """Exact response at the end of an interval of length tau to a force that starts at
    its beginning: a unit step (order 0: Gamma_0 = tau phi_1(B tau) [0; 1]) or a unit
    ramp (order 1: Gamma_1 = tau^2 phi_2(B tau) [0; 1]), per mode as (q, p); the
    variation-of-constants integrals of (s - sigma)_+^order (Hochbruck & Ostermann 2010,
    Eq. 2.9). w, c broadcast against tau."""
    f = _block_fn(w, c, tau, order + 1)
    scale = tau ** (order + 1)
    return (scale * f[1], scale * f[3])


# ------------------------------------------------------------------ GMS jump cells

def gms_jump_cells(gms, ratio: float = 20.0, max_cells: int = 8, periods: int = 1) -> tuple:
    """Cells (i, i+1) of a periodic GMS table (n_phase,) that hold a jump: the pair
    entering or leaving, which the table's linear interpolation ramps over one cell. A
    cell is a jump when its increment exceeds `ratio` times both neighbours' and 1 % of
    the table's range (a smooth table, helical or ramped by tip relief, has none). A table
    over `periods` mesh periods (a faulted tooth): the cells within one period (indices
    mod n_phase / periods) that hold a jump in any period, largest first. Concrete tables
    only (host side)."""
    g = np.asarray(gms, dtype=float)
    d = np.abs(np.roll(g, -1) - g)
    rng = float(np.max(g) - np.min(g))
    nb = np.maximum(np.roll(d, 1), np.roll(d, -1))
    jump = (d > ratio * nb) & (d > 0.01 * rng) & (rng > 0)
    idx = np.nonzero(jump)[0]
    n1 = g.shape[-1] // int(periods)
    best: dict = {}
    for i in idx:
        c = int(i) % n1
        best[c] = max(best.get(c, 0.0), float(d[i]))
    top = sorted(best, key=lambda c: -best[c])[:max_cells]
    return tuple(sorted(top))


class BatchedGMS(eqx.Module):
    """Per-draw GMS tables of one mesh (faults or geometry varying over a batch):
    table (B, n_phase) [N/m] over one mesh period, and its jump cells (B, n_cells) int32
    (`from_tables` finds them, host side). The modal basis stays that of the simulator's
    system; dk = table - k_mean(system)."""

    table: jnp.ndarray
    cells: jnp.ndarray
    n_periods: int = eqx.field(static=True, default=1)    # mesh periods a table spans

    @staticmethod
    def from_tables(tables, ratio: float = 20.0, n_periods: int = 1, n_cells: int = 1) -> "BatchedGMS":
        """From tables (B, n_phase) over n_periods mesh periods each (host side); at least
        n_cells jump cells per table (padded: a fixed count keeps one compile per shape)."""
        t = np.asarray(tables, dtype=float)
        P = _checks.integer("n_periods", n_periods, 1, 100_000)
        if t.ndim == 2 and t.shape[1] % P:
            raise ValueError(f"tables' length {t.shape[1]} is not a multiple of n_periods = {P}")
        if t.ndim != 2 or t.shape[1] < 16:
            raise ValueError(f"tables must be (draws, n_phase >= 16), got shape {t.shape}")
        if not np.all(np.isfinite(t)) or np.any(t <= 0):
            raise ValueError("tables must be finite and positive [N/m]")
        cells = [gms_jump_cells(row, ratio, periods=P) for row in t]
        n_c = max(1, int(n_cells), max(len(c) for c in cells))
        arr = np.zeros((t.shape[0], n_c), dtype=np.int32)
        for i, c in enumerate(cells):
            c = list(c) + [int(np.argmax(np.abs(np.roll(t[i], -1) - t[i]))) % (t.shape[1] // P)] * (n_c - len(c))
            arr[i] = c[:n_c]
        # a padded cell repeats a real one with J = 0 (see _gms_events): mark it negative
        for i, c in enumerate(cells):
            for k in range(len(c), n_c):
                arr[i, k] = -1 - arr[i, k]
        return BatchedGMS(table=jnp.asarray(t), cells=jnp.asarray(arr), n_periods=P)


# ------------------------------------------------------------------ static configuration

@dataclasses.dataclass(frozen=True)
class _Static:
    active: tuple            # active mode indices
    n_mesh: int
    fs: float
    S: int                   # steps per output sample
    M: int                   # sub-samples per step of the state-independent force (even)
    K: int                   # output samples per block (the phase is linearised over a block)
    n_sb: int                # blocks per diffrax step
    n_lead: int
    n_out: int
    n_macro: int
    phase: str
    dtype: str
    gms_cells: tuple         # per mesh: jump cells of the shared table
    n_events: tuple          # per mesh: events per class per block (static bound)
    channels: tuple          # ((kind, arg), ...) per output channel
    slow: tuple = ()         # per active mode: w K / fs < 1 (phase-rate modes; fixed at construction)
    gms_periods: tuple = ()  # per mesh: mesh periods the shared GMS table spans (faults: > 1)

    @property
    def h(self) -> float:
        return 1.0 / (self.fs * self.S)

    @property
    def n_active(self) -> int:
        return len(self.active)


class _Plan(eqx.Module):
    """Draw-independent arrays (traceable functions of the System)."""

    w: jnp.ndarray           # (n_a,)
    c: jnp.ndarray           # (n_a,)
    b: jnp.ndarray           # (R, n_a) rows b0_0, b1_0, b0_1, ...
    kappa: jnp.ndarray       # (R,) 1 or E[z^2]
    g: jnp.ndarray           # (J, n_a): the phase DOF of each mesh's driver in modal coordinates
    g_slow: jnp.ndarray      # (J, n_a): its modes slower than the block (w T_block < 1): the
                             #   phase rate of a block (faster ones would be extrapolated wrongly)
    cph: tuple               # (J,) phase_sign z / 2 pi [mesh periods per rad] (floats)
    E: tuple                 # 4 x (n_a,): e^{Bh}
    PC: jnp.ndarray          # (3R + 2J + n_ch, 2n_a): [b^T; b^T E(h/2); b^T E(h); phase at the
                             #   steps' middles; phase; C_y] on (q, p)
    G1: jnp.ndarray          # (R, R): b^T Q b
    HmG: jnp.ndarray         # (R, R): b^T E(h/2) Q b - G1
    F: jnp.ndarray           # (2n_a, 3R): ETDRK4 weights f1, f2, f3 on the rows
    Wx: jnp.ndarray          # (J, 2n_a, M+1): first-order hold of f_j over a step (force -f_j b0_j)
    Wd: jnp.ndarray          # (J, R, M+1): its projections b^T X
    Wda: jnp.ndarray         # (J, R, M+1): b^T X(h/2) (first half)
    T0: jnp.ndarray          # (J, 2, 2n_a, M): tail sums of the weights after sub-interval k
    T1: jnp.ndarray          #   (full step, half step), the same weighted by t_m - t0
    Cs: jnp.ndarray          # (n_ch, R)
    Ce: jnp.ndarray          # (n_ch, J)


def _build_plan(system: System, st: _Static, rows_lin, lin_names) -> _Plan:
    act = np.asarray(st.active)
    w = system.modal_omega[act]
    c = system.modal_c[act]
    Phi = system.modal_phi[:, act]
    h, M = st.h, st.M
    rows, kap = [], []
    for m in system.meshes:
        rows += [Phi.T @ m.h0, Phi.T @ m.h1]
        kap += [jnp.asarray(1.0, jnp.float64), jnp.asarray(m.ez2, jnp.float64)]
    b = jnp.stack(rows)
    kappa = jnp.stack(kap)
    R = b.shape[0]
    J = len(system.meshes)
    n_a = w.shape[0]
    g = jnp.stack([Phi[m.phase_dof] for m in system.meshes])
    slow = np.asarray(st.slow, dtype=bool)          # static: chosen from the constructor's system
    g_slow = g * jnp.asarray(slow, jnp.float64)[None]
    cph = tuple(float(m.phase_sign) * float(m.teeth_driver) / (2.0 * math.pi) for m in system.meshes)
    E = _block_fn(w, c, h, 0)
    E2 = _block_fn(w, c, h / 2, 0)
    Qq, Qp = (0.5 * h * v for v in _force_col(_block_fn(w, c, h / 2, 1)))
    col = _force_col
    p1, p2, p3 = (col(_block_fn(w, c, h, k)) for k in (1, 2, 3))
    f1 = tuple(h * (x - 3 * y + 4 * z) for x, y, z in zip(p1, p2, p3))    # Cox & Matthews (2002), Eq. 29
    f2 = tuple(2 * h * (y - 2 * z) for y, z in zip(p2, p3))
    f3 = tuple(h * (4 * z - y) for y, z in zip(p2, p3))
    zero = jnp.zeros_like(b)
    bq = jnp.concatenate([b, zero], 1)                     # b^T on (q, p)
    G1 = (b * Qq) @ b.T
    H = (b * (E2[0] * Qq + E2[1] * Qp)) @ b.T              # b^T E(h/2) Q b
    F = jnp.concatenate([jnp.concatenate([(fq * b).T for fq in (f1[0], f2[0], f3[0])], 1),
                         jnp.concatenate([(fp * b).T for fp in (f1[1], f2[1], f3[1])], 1)], 0)
    # first-order hold over sub-intervals dl = h / M (Hochbruck & Ostermann 2010, Sec. 2.2):
    # an interval contributes dl (phi1 - phi2)(B dl) [0;1] to its left sample's weight and
    # dl phi2(B dl) [0;1] to its right one's, propagated by e^{B dl} to the end.
    dl = h / M
    Ed = _block_fn(w, c, dl, 0)
    A = tuple(dl * (x - y) for x, y in zip(col(_block_fn(w, c, dl, 1)), col(_block_fn(w, c, dl, 2))))
    Bw = tuple(dl * x for x in col(_block_fn(w, c, dl, 2)))
    vA, vB = [A], [Bw]
    for _ in range(M):
        vA.append(_mv(Ed, vA[-1]))
        vB.append(_mv(Ed, vB[-1]))

    def weights(n_int):
        Wm = []
        for m_ in range(n_int + 1):
            q = jnp.zeros_like(w)
            p = jnp.zeros_like(w)
            if m_ <= n_int - 1:
                q, p = q + vA[n_int - 1 - m_][0], p + vA[n_int - 1 - m_][1]
            if m_ >= 1:
                q, p = q + vB[n_int - m_][0], p + vB[n_int - m_][1]
            Wm.append(jnp.concatenate([q, p]))
        # an event in sub-interval k: the samples after it belong to the function continued
        # from before it, so its correction removes their weights times the event's shape
        # there: 1 (a jump) or t_m - sigma (a kink): tail sums T0 and T1 = sum m dl W_m
        T0 = [sum(Wm[k + 1:]) for k in range(n_int)]
        T1 = [sum(m_ * dl * Wm[m_] for m_ in range(k + 1, n_int + 1)) for k in range(n_int)]
        return jnp.stack(Wm, -1), jnp.stack(T0, -1), jnp.stack(T1, -1)

    Wf, T0f, T1f = weights(M)
    Wa, T0a, T1a = weights(M // 2)
    Wa = jnp.concatenate([Wa, jnp.zeros((2 * n_a, M // 2))], 1)           # (2n_a, M+1)
    pad = lambda T: jnp.concatenate([T, jnp.zeros((2 * n_a, M - T.shape[1]))], 1)
    Wx, Wd, Wda, T0s, T1s = [], [], [], [], []
    for j in range(J):
        b02 = -jnp.concatenate([b[2 * j], b[2 * j]])[:, None]               # force -f_j along h0_j
        Wx.append(b02 * Wf)
        Wd.append(bq @ (b02 * Wf))
        Wda.append(bq @ (b02 * Wa))
        T0s.append(jnp.stack([b02 * T0f, b02 * pad(T0a)]))
        T1s.append(jnp.stack([b02 * T1f, b02 * pad(T1a)]))
    # output rows: accelerations = Phi (b^T s - b0^T f - c p - w^2 q~)
    Cy, Cs, Ce = [], [], []
    for kind, arg in st.channels:
        cy = jnp.zeros(2 * n_a)
        cs = jnp.zeros(R)
        ce = jnp.zeros(J)
        if kind == "lin":
            rp = rows_lin[lin_names.index(arg)] @ Phi            # (n_a,)
            cy = jnp.concatenate([-rp * w**2, -rp * c])
            cs = b @ rp
            ce = -(b[0::2] @ rp)
        elif kind == "speed":
            cy = jnp.concatenate([jnp.zeros(n_a), Phi[arg] / (2 * jnp.pi)])
        elif kind == "dte":
            cy = jnp.concatenate([b[2 * arg], jnp.zeros(n_a)])
        elif kind == "force":                                   # F_c = k_mean d - s_0 + f
            km = system.meshes[arg].k_mean
            cy = jnp.concatenate([km * b[2 * arg], jnp.zeros(n_a)])
            cs = cs.at[2 * arg].set(-1.0)
            ce = ce.at[arg].set(1.0)
        Cy.append(cy)
        Cs.append(cs)
        Ce.append(ce)
    ph = jnp.stack([jnp.concatenate([cj * g[j], 0.5 * h * cj * g[j]]) for j, cj in enumerate(cph)]
                   + [jnp.concatenate([cj * g[j], jnp.zeros(n_a)]) for j, cj in enumerate(cph)])
    PC = jnp.concatenate([bq, jnp.concatenate([b * E2[0], b * E2[1]], 1),
                          jnp.concatenate([b * E[0], b * E[1]], 1), ph, jnp.stack(Cy)], 0)
    dt = jnp.dtype(st.dtype)
    cast = lambda x: jax.tree_util.tree_map(lambda a: jnp.asarray(a, dt), x)
    return _Plan(w=w, c=c, b=b, kappa=kappa, g=g, g_slow=g_slow, cph=cph, E=cast(tuple(E)), PC=cast(PC), G1=cast(G1),
                 HmG=cast(H - G1), F=cast(F), Wx=jnp.stack(Wx), Wd=jnp.stack(Wd), Wda=jnp.stack(Wda),
                 T0=jnp.stack(T0s), T1=jnp.stack(T1s), Cs=cast(jnp.stack(Cs)), Ce=cast(jnp.stack(Ce)))


# ------------------------------------------------------------------ per-draw data

class _MeshDraw(eqx.Module):
    """Per-draw inputs of one mesh."""

    nu: jnp.ndarray            # (B,) nominal mesh frequency [meshes/s]
    u_s0: jnp.ndarray          # (B,) the driver's static rotation under F_const [rad]
    gms: Any                   # (n_phase,) shared, or BatchedGMS
    k_mean: jnp.ndarray        # scalar
    offset: Any                # None, or (B, n_phase) crowning force offset
    exc: Any                   # None, MeshExcitation or PeriodicForce (batched)
    exc_events: bool = eqx.field(static=True)
    exc_nominal: bool = eqx.field(static=True)    # excitation looked up by the nominal phase
    combined: bool = eqx.field(static=True, default=False)   # exc's table holds all of f (dk d_ref too)
    periods: int = eqx.field(static=True, default=1)         # mesh periods of a shared gms table


class _Draws(eqx.Module):
    meshes: tuple
    d_ref: jnp.ndarray         # (R, B) reference compressions (tilt rows 0): the dk split's
    d_o: jnp.ndarray           # (R, B) d - d_ref - b . q~ (the chain's offset)
    c0: jnp.ndarray            # (n_ch, B) per-draw channel constants


class _Jumps:
    """Jump cells of a GMS table at trace time: cl (n_c, B) their indices within one mesh
    period (float), n1 points per mesh period, and `at(ci, count)`: cell ci's increment J
    in the mesh period `count` (an integer-valued array (..., B), e.g. a crossing's n):
    the table ramps by J over tau in [count + c / n1, count + (c + 1) / n1]. A table over P
    mesh periods (a faulted tooth) has its own increment in each period."""

    def __init__(self, gms, cells, periods: int, B: int):
        if isinstance(gms, BatchedGMS):
            self.tab, self.P = gms.table.T, gms.n_periods                       # (n, B)
            real = gms.cells >= 0
            self.real = real.T.astype(jnp.float64)                            # (n_c, B)
            self.ci = jnp.where(real, gms.cells, -1 - gms.cells).T              # (n_c, B) int
        else:
            self.tab, self.P = gms, periods
            self.real = jnp.ones((len(cells), B))
            self.ci = jnp.asarray(np.asarray(cells, dtype=np.int32).reshape(-1, 1) + np.zeros((1, B), np.int32))
        self.n = self.tab.shape[0]
        self.n1 = self.n // self.P
        self.cl = self.ci.astype(jnp.float64)
        self.n_c = self.ci.shape[0]

    def at(self, ci: int, count):
        c = self.ci[ci]
        p = wrap_int(count, self.P) if self.P > 1 else 0
        i0 = p * self.n1 + c
        i1 = (i0 + 1) % self.n
        if self.tab.ndim == 2:                                                 # per draw
            shape = jnp.broadcast_shapes(jnp.shape(i0), (1, self.tab.shape[1]))
            i0, i1 = jnp.broadcast_to(i0, shape), jnp.broadcast_to(i1, shape)
            return (jnp.take_along_axis(self.tab, i1, 0) - jnp.take_along_axis(self.tab, i0, 0)) * self.real[ci]
        return (self.tab[i1] - self.tab[i0]) * self.real[ci]


def _gms_value(gms, cells, tau, periods: int = 1):
    """The GMS table at tau (T, B) (linear interpolation, as `MeshData.stiffness`; a table
    spans `periods` mesh periods, a BatchedGMS its own n_periods) and its jump cells
    (`_Jumps`)."""
    B = tau.shape[-1]
    if isinstance(gms, BatchedGMS):
        return _table_lookup(gms.table, tau, gms.n_periods), _Jumps(gms, (), gms.n_periods, B)
    n = gms.shape[-1]
    # the remainder of tau first, as the Simulator's MeshData.stiffness: with the product first
    # (one wrap of tau n / P) the spur gradient test's d RMS / d zeta moved by 6e-4 while its
    # values and finite differences did not (tests/test_modal.py)
    k = periodic_interp(gms, jnp.mod(tau, float(periods)) * (n / periods))
    return k, _Jumps(gms, cells, periods, B)


def _jump_model(k, tau, jumps: _Jumps):
    """k with each jump cell's ramp replaced by a jump of its increment at the cell's
    centre (same zeroth and first moments): the stage values of the chain's dk."""
    u = wrap(tau, 1.0) * jumps.n1
    cnt = jnp.floor(tau)
    for ci in range(jumps.n_c):
        x = u - jumps.cl[ci][None]
        inside = (x >= 0.0) & (x < 1.0)
        k = k + jnp.where(inside, jumps.at(ci, cnt) * ((x >= 0.5).astype(k.dtype) - x), 0.0)
    return k


def _crossings(tau0, nu, beta, T, h, n_ev):
    """The first n_ev crossings of tau = beta (mod 1) in (t0, t0 + T] for tau(t0) = tau0
    (B,): relative times r (n_ev, B), valid mask, step index i and sigma in (0, h], and
    the integer n with tau = n + beta at the crossing."""
    n1 = jnp.floor(tau0 - beta) + 1.0
    e = jnp.arange(n_ev, dtype=jnp.float64)[:, None]
    n = n1[None] + e
    r = (n + beta - tau0) / nu
    valid = r <= T * (1.0 + 1e-12)
    i = jnp.clip(jnp.ceil(r / h - 1e-12) - 1.0, 0.0, None)
    sigma = r - i * h
    n_steps = int(round(T / h))
    i = jnp.clip(i, 0, n_steps - 1).astype(jnp.int32)
    return r, valid, i, sigma, n


def _onehot_steps(i, valid, n_steps, dtype=jnp.float64):
    """(n_ev, B) step indices -> (n_steps, n_ev, B) one-hot weights."""
    return ((jnp.arange(n_steps)[:, None, None] == i[None]) & valid[None]).astype(dtype)


def _exc_force(exc, tau):
    """Batched excitation (leading axis B) at tau (T, B) -> (T, B) [N]."""
    return jax.vmap(lambda e, t: e.force(t), in_axes=(0, 1), out_axes=1)(exc, tau)


def _exc_mean(exc, B):
    """Mean over the hunting period of a batched excitation's force (B,) [N]: for a
    MeshExcitation (1/z_p) sum_i int P_i + (1/z_g) sum_j int G_j per mesh period (one
    pair engages per mesh period; the curves are linear between their lam points)."""
    if exc is None:
        return jnp.zeros(B)
    if hasattr(exc, "P"):
        n = exc.P.shape[-1]
        trap = lambda A: jnp.sum(A, -1) - 0.5 * (A[..., 0] + A[..., -1])
        dx = exc.eps_alpha * exc.lam_max / (n - 1)                           # (B,) per lam point
        return dx * (jnp.mean(trap(exc.P), -1) + jnp.mean(trap(exc.G), -1))
    return jnp.mean(exc.values, -1)


def _exc_jumps(exc, n, kind: str):
    """Jumps (n_ev, B) of a batched MeshExcitation at the crossing counts n (n_ev, B):
    'in': pair n engages (J = F_n(0)); 'out': pair n - floor(eps') leaves (J = -F(end))."""
    eps_p = exc.eps_alpha * exc.lam_max                     # (B,)
    if kind == "in":
        m = n
        col = 0
    else:
        m = n - jnp.floor(eps_p)[None]
        col = -1
    ip = wrap_int(m, exc.z_p)
    ig = wrap_int(m, exc.z_g)
    Pc = exc.P[:, :, col]                                    # (B, z_p)
    Gc = exc.G[:, :, col]
    val = jnp.take_along_axis(Pc.T, ip, 0) + jnp.take_along_axis(Gc.T, ig, 0)
    return val if kind == "in" else -val


# ------------------------------------------------------------------ one block

def _macro_step(plan: _Plan, st: _Static, dr: _Draws, t0, Y):
    """Advance the state Y (2n_a, B) over one block of K samples from t0; returns the new
    state and the block's outputs (K, n_ch, B) at t0 + k / fs (module doc)."""
    K, S, M, h = st.K, st.S, st.M, st.h
    KS = K * S
    dt = jnp.dtype(st.dtype)
    n_a = st.n_active
    n2 = 2 * n_a
    B = Y.shape[-1]
    J = st.n_mesh
    R = 2 * J
    T = KS * h
    dl = h / M
    t0 = jnp.asarray(t0, jnp.float64)
    rel = dl * jnp.arange(-1, KS * M + 1, dtype=jnp.float64)              # sub-sample times - t0
    Yf = Y.astype(jnp.float64)
    q0, p0 = Yf[:n_a], Yf[n_a:]
    wcol = plan.w[:, None, None]
    ccol = plan.c[:, None, None]
    bq = jnp.concatenate([plan.b, jnp.zeros_like(plan.b)], 1)

    def events(acc, j, A, i, sigma, valid, order, rate):
        """Corrections (KS, 2n_a + 2R, B) of [X; b^T X; b^T X(h/2)] for force events of mesh
        j's h0 row at sigma in step i: jumps of size A (order 0) or kinks of slope change A
        [1/s] (order 1), added to the first-order hold of the function continued from
        before the event (module doc); and (KS, 2n_a, B) the response to the event's time
        moving by -(sigma - h/2) / nu' per unit rate of the phase residual (an impulse A G
        for a jump, a step A Gamma_0 for a kink): the residual at the event's own instant
        rather than at the step's middle."""
        Zc, Dt = acc
        oh = _onehot_steps(i, valid, KS)                                     # (KS, E, B)
        kk = jnp.clip(jnp.ceil(sigma / dl - 1e-9) - 1, 0, M - 1).astype(jnp.int32)
        b2 = jnp.concatenate([plan.b[2 * j], plan.b[2 * j]])[:, None, None]
        parts = []
        for half, end in enumerate((h, 0.5 * h)):
            ka = jnp.clip(kk, 0, (M if half == 0 else M // 2) - 1)
            gq, gp = _gamma(wcol, ccol, jnp.clip(end - sigma, 0.0, None)[None], order)   # (n_a, E, B)
            tail = jnp.take(plan.T0[j, half], ka, axis=1)
            if order == 1:
                tail = jnp.take(plan.T1[j, half], ka, axis=1) - sigma[None] * tail
            corr = -b2 * jnp.concatenate([gq, gp]) - tail                   # (2n_a, E, B)
            inside = valid & (sigma <= end * (1 + 1e-12))
            parts.append(jnp.einsum("keb,ceb->kcb", oh, corr * (A * inside)[None]))
        X, Xa = parts
        out = jnp.concatenate([X, jnp.einsum("rc,kcb->krb", bq, X), jnp.einsum("rc,kcb->krb", bq, Xa)], 1)
        Zc = out if Zc is None else Zc + out
        if st.phase == "state":
            shape = (_force_col(_block_fn(wcol, ccol, (h - sigma)[None], 0)) if order == 0
                     else _gamma(wcol, ccol, (h - sigma)[None], 0))
            d = -b2 * jnp.concatenate(shape) * (A * valid * (sigma - 0.5 * h) / rate[None])[None]
            d = jnp.einsum("keb,ceb->kcb", oh, d)
            Dt = d if Dt is None else Dt + d
        return Zc, Dt

    chans = []                 # (mesh j, follows the state phase, samples (KS M + 1, B), rate, Zc)
    dk_u, dk_m, dk_c, gev, Lks, cvgs = [], [], [], [], [], []
    for j, md in enumerate(dr.meshes):
        r0 = 2 * j
        cj = plan.cph[j]
        if st.phase == "state":                  # the phase and its rate from the block's start state
            ug = plan.g[j] @ q0
            vg = plan.g_slow[j] @ p0
            tau0 = md.nu * t0 + cj * (ug + md.u_s0)
            rate = md.nu + cj * vg
            tmid = (jnp.arange(KS, dtype=jnp.float64) + 0.5) * h
            Lks.append(cj * (ug[None] + vg[None] * tmid[:, None]))          # (KS, B) at the steps' middles
            cvgs.append(cj * vg)
        else:
            tau0, rate = md.nu * t0, md.nu
        tau = tau0[None] + rate[None] * rel[:, None]                          # (KS M + 2, B)
        tau_e0, rate_e = (md.nu * t0, md.nu) if md.exc_nominal else (tau0, rate)
        if md.combined:                          # f is all in the excitation's table
            st_tau = tau[1::M // 2]
            k, jumps = _gms_value(md.gms, st.gms_cells[j], st_tau, md.periods)
            fk = jnp.zeros_like(tau)
            st_dk = k - md.k_mean
        else:
            k, jumps = _gms_value(md.gms, st.gms_cells[j], tau, md.periods)
            fk = (k - md.k_mean) * dr.d_ref[r0][None]                        # the table exactly: f
            if md.offset is not None:
                fk = fk + _table_lookup(md.offset, tau)
            k, st_tau = k[1:], tau[1:]
            st_dk = _jump_model(k[::M // 2], st_tau[::M // 2], jumps) - md.k_mean   # chain: ramps as jumps
        du, dm, dc = st_dk[0:-1:2], st_dk[1::2], st_dk[2::2]
        Zk = (None, None)
        cl, n_ph = jumps.cl, jumps.n1
        gsum = [0.0] * (5 if st.phase == "state" else 2)      # the cells' jump responses, summed (below)
        for ci in range(jumps.n_c):
            # f: the table's ramp exactly, two kinks of slope +-J n nu' at the cell's ends
            for pos, sign in ((cl[ci] / n_ph, 1.0), ((cl[ci] + 1.0) / n_ph, -1.0)):
                _, valid, i, sigma, cnt = _crossings(tau0, rate, pos, T, h, st.n_events[j])
                A = sign * jumps.at(ci, cnt) * n_ph * rate[None] * valid          # slope change [1/s]
                Zk = events(Zk, j, A * dr.d_ref[r0][None], i, sigma, valid, 1, rate)
            # the chain's dk: a jump J at the cell's centre
            _, valid, i, sigma, cnt = _crossings(tau0, rate, (cl[ci] + 0.5) / n_ph, T, h, st.n_events[j])
            Jv = jumps.at(ci, cnt) * valid
            oh = _onehot_steps(i, valid, KS)
            dm = dm - jnp.einsum("keb,eb->kb", oh, Jv * (sigma <= 0.5 * h))  # stages after it: continued
            dc = dc - jnp.einsum("keb,eb->kb", oh, Jv)
            # the jump's response Gamma_0(h - sigma) J (d - d_ref)(sigma) and, in the state phase,
            # its time moving with the phase's residual: to first order an impulse J d dtau / nu'
            # (the jump comes earlier) with the impulse response G(h - sigma), dtau at the jump
            # dtau_mid + (s - 1/2) h dtau'. With s = sigma / h and (d - d_ref)(sigma) = d_u +
            # s (d_c - d_u) (linear), a step's sum over the cells is c0 V0 + c1 V1 (V0, V1 the
            # compressions' force vectors, in the chain) with c0 = A0 + I0 (dtau - dtau' h / 2)
            # + I1 dtau' h, c1 = A1 + I1 dtau + I2 dtau' h: the cells' sums A0 = sum Gamma J,
            # A1 = sum Gamma J s, I0 = sum G J / nu', I1 = sum G J s / nu', I2 = sum G J (s - 1/2) s / nu'
            s_ = sigma / h
            gam = jnp.concatenate(_gamma(wcol, ccol, (h - sigma)[None], 0)) * Jv[None]
            parts = [gam, gam * s_[None]]
            if st.phase == "state":
                gi = jnp.concatenate(_force_col(_block_fn(wcol, ccol, (h - sigma)[None], 0))) * (Jv / rate[None])[None]
                parts += [gi, gi * s_[None], gi * ((s_ - 0.5) * s_)[None]]
            gsum = [a + jnp.einsum("keb,ceb->kcb", oh, v) for a, v in zip(gsum, parts)]
        if jumps.n_c:
            gev.append((tuple(gsum), j))
        fe, Ze = None, (None, None)
        if md.exc is not None:
            fe = _exc_force(md.exc, tau_e0[None] + rate_e[None] * rel[:, None])
            if md.exc_events:                                                # profile-force jumps
                eps_p = md.exc.eps_alpha * md.exc.lam_max
                for kind, beta_e in (("in", jnp.zeros(B)), ("out", wrap(eps_p, 1.0))):
                    _, valid, i, sigma, n = _crossings(tau_e0, rate_e, beta_e, T, h, st.n_events[j])
                    Ze = events(Ze, j, _exc_jumps(md.exc, n, kind) * valid, i, sigma, valid, 0, rate_e)
        state = st.phase == "state"
        add = lambda a, b: a if b is None else (b if a is None else a + b)
        if md.combined:
            fk = None
        if fe is not None and md.exc_nominal and state:
            chans += [(j, True, fk, rate, Zk), (j, False, fe, rate_e, (Ze[0], None))]
        else:
            f = fe if fk is None else (fk if fe is None else fk + fe)
            chans.append((j, state, f, rate, (add(Zk[0], Ze[0]), add(Zk[1], Ze[1]))))
        dk_u.append(du)
        dk_m.append(dm)
        dk_c.append(dc)
    # each channel's samples carry one point before the block: the slope at the sample times,
    # for the outputs' direct feedthrough of f at the state phase (first order, as the chain)
    slopes = tuple((j, (f[2:KS * M + 1:S * M] - f[0:KS * M - 1:S * M]) / (2 * dl), rate)
                   for j, fl, f, rate, _ in chans if fl)
    chans = [(j, fl, f[1:], rate, Z) for j, fl, f, rate, Z in chans]
    kap = plan.kappa[None, :, None]
    rows_mesh = [r // 2 for r in range(R)]
    cast = lambda a: a.astype(dt)
    xs = dict(DKu=cast(-kap * jnp.stack([dk_u[j] for j in rows_mesh], 1)),     # (KS, R, B)
              DKm=cast(-kap * jnp.stack([dk_m[j] for j in rows_mesh], 1)),
              DKc=cast(-kap * jnp.stack([dk_c[j] for j in rows_mesh], 1)),
              fs=tuple(cast(f[0:KS * M:M]) for _, _, f, _, _ in chans),          # (KS, B) f at the steps' starts
              fe=tuple(cast(f[M:KS * M + 1:M]) for _, _, f, _, _ in chans),      # and ends
              Dt=tuple(None if Z[1] is None else cast(Z[1]) for *_, Z in chans),
              gev=tuple(tuple(cast(a) for a in g_) for g_, _ in gev))
    if Lks:
        xs["Lk"] = cast(jnp.stack(Lks, 1))                                   # (KS, J, B)
    gmesh = tuple(g_[-1] for g_ in gev)
    fstart = []
    for j in range(J):
        fj = sum(f for jj, _, f, _, _ in chans if jj == j)
        fstart.append(fj[0:KS * M:S * M])
    f0s = cast(jnp.stack(fstart, 1))                                          # (K, J, B)
    # the first-order hold's response over every step of the block at once, ahead of the
    # chain: [X; b^T X; b^T X(h/2)] (KS, 2n_a + 2R, B) per channel, plus its events' corrections
    Zs = []
    for (j, _, f, _, Z), fe_ in zip(chans, xs["fe"]):
        Wm = cast(jnp.concatenate([plan.Wx[j], plan.Wd[j], plan.Wda[j]], 0))     # (2n_a + 2R, M+1)
        Fw = jnp.concatenate([cast(f[:KS * M]).reshape(KS, M, B), fe_[:, None]], 1)   # (KS, M+1, B)
        Zj = jnp.einsum("cm,kmb->kcb", Wm, Fw)
        Zs.append(Zj if Z[0] is None else Zj + cast(Z[0]))
    xs["Z"] = tuple(Zs)
    follow = tuple((ci, j, cast(1.0 / rate)) for ci, (j, fl, _, rate, _) in enumerate(chans) if fl)
    cvg = [cast(v) for v in cvgs]
    E = plan.E
    PC, G1, HmG, F = plan.PC, plan.G1, plan.HmG, plan.F
    do = cast(dr.d_o)
    bT = plan.b.astype(dt)
    b0s = [bT[2 * j][:, None] for j in range(J)]
    kap_d = cast(plan.kappa[:, None])
    w2 = cast(plan.w[:, None] ** 2)
    cm = cast(plan.c[:, None])

    def one_step(Yc, x):
        X = 0.0
        xd = 0.0
        xad = 0.0
        Xc = []
        for Z in x["Z"]:                                                      # (2n_a + 2R, B)
            Xc.append(Z[:n2])
            X = X + Z[:n2]
            xd = xd + Z[n2:n2 + R]
            xad = xad + Z[n2 + R:]
        pr = PC @ Yc                                                          # (3R + J + n_ch, B)
        du_, pE2, pE = pr[:R] + do, pr[R:2 * R] + do, pr[2 * R:3 * R] + do  # d - d_ref at the stages
        su = x["DKu"] * du_
        dEu = pE2 + xad
        sa = x["DKm"] * (dEu + G1 @ su)
        sb = x["DKm"] * (dEu + G1 @ sa)
        dc_ = pE + xd + HmG @ su + 2.0 * (G1 @ sb)
        sc = x["DKc"] * dc_
        q, p = Yc[:n_a], Yc[n_a:]
        Y1 = jnp.concatenate([E[0][:, None] * q + E[1][:, None] * p, E[2][:, None] * q + E[3][:, None] * p])
        Y1 = Y1 + F @ jnp.concatenate([su, sa + sb, sc]) + X
        dtaus = [pr[3 * R + j] - x["Lk"][j] for j in range(J)] if "Lk" in x else None
        # the residual's rate: c g . p (from the two phase rows) minus the block line's
        drates = ([(pr[3 * R + j] - pr[3 * R + J + j]) * (2.0 / h) - cvg[j] for j in range(J)]
                  if dtaus is not None else None)
        for sums, jm in zip(x["gev"], gmesh):            # the jumps of mesh jm's cells in this step
            rr = slice(2 * jm, 2 * jm + 2)
            V0 = bT[rr].T @ (-kap_d[rr] * du_[rr])                           # (n_a, B)
            V1 = bT[rr].T @ (-kap_d[rr] * (dc_[rr] - du_[rr]))
            c0, c1 = sums[0], sums[1]
            if dtaus is not None:
                I0, I1, I2 = sums[2:]
                dth = drates[jm] * h
                c0 = c0 + I0 * (dtaus[jm] - 0.5 * dth) + I1 * dth
                c1 = c1 + I1 * dtaus[jm] + I2 * dth
            Y1 = Y1 + c0 * jnp.concatenate([V0, V0]) + c1 * jnp.concatenate([V1, V1])
        for ci, j, inv_rate in follow:                 # the phase's residual to first order
            dtau = dtaus[j]
            Xq, Xp = Xc[ci][:n_a], Xc[ci][n_a:]
            fs_, fe_ = x["fs"][ci], x["fe"][ci]
            b0 = b0s[j]
            Xd = jnp.concatenate([Xp + b0 * (E[1][:, None] * fs_),
                                  -w2 * Xq - cm * Xp + b0 * (E[3][:, None] * fs_ - fe_)])
            Y1 = Y1 + Xd * (dtau * inv_rate)
            if x["Dt"][ci] is not None:
                Y1 = Y1 + x["Dt"][ci] * drates[j]
        return Y1, (pr[3 * R + 2 * J:], su, dtaus, pr[3 * R + J:3 * R + 2 * J], du_)

    slope_rates = tuple((j, cast(1.0 / rate)) for j, _, rate in slopes)
    # meshes with jumps (spur): the outputs' direct feedthrough at the sample's exact state
    # phase, from the tables (a jump between the block's line and the state phase would
    # otherwise move a whole jump into or out of a sample); smooth ones: to first order
    exact = tuple(st.phase == "state" and (bool(st.gms_cells[j]) or md.exc_events)
                  for j, md in enumerate(dr.meshes))

    def sample(Yc, x):
        # the sample's first step gives its outputs; the other S - 1 steps are a loop of their
        # own, unrolled when there are at most 2 (S copies of the step made the program long:
        # bgu spur at 20 kHz, 10 steps per sample, compiled in 24 s and ran 4 x 0.2 s in 1.9 s,
        # now 21 s and 1.2 s; docs/performance.md)
        Yc, (cy, su, dtaus, ph, dd) = one_step(Yc, jax.tree_util.tree_map(lambda a: a[0], x["steps"]))
        f0 = x["f0"]
        for (j, inv_rate), sl in zip(slope_rates, x["sl"]):              # f at the state phase
            if not exact[j]:
                f0 = f0.at[j].add(sl * dtaus[j] * inv_rate)
        for j, md in enumerate(dr.meshes):
            if exact[j]:
                tn = md.nu * x["t"]
                tau = tn + ph[j].astype(jnp.float64) + plan.cph[j] * md.u_s0
                f_j, dk_j = _force_at(md, tau[None], (tn if md.exc_nominal else tau)[None], dr.d_ref[2 * j])
                f0 = f0.at[j].set(f_j[0].astype(dt))
                su = su.at[2 * j:2 * j + 2].set(
                    (-plan.kappa[2 * j:2 * j + 2, None] * dk_j * dd[2 * j:2 * j + 2]).astype(dt))
        out = cy + plan.Cs @ su + plan.Ce @ f0
        if S > 1:
            rest = jax.tree_util.tree_map(lambda a: a[1:], x["steps"])
            Yc, _ = jax.lax.scan(lambda Y_, xx: (one_step(Y_, xx)[0], None), Yc, rest,
                                 unroll=S - 1 if S <= 3 else 1)
        return Yc, out

    steps = jax.tree_util.tree_map(lambda a: a.reshape((K, S) + a.shape[1:]), xs)
    tk = t0 + jnp.arange(K, dtype=jnp.float64) / st.fs
    Y1, out = jax.lax.scan(sample, Y.astype(dt), dict(steps=steps, f0=f0s, t=tk,
                                                       sl=tuple(cast(v) for _, v, _ in slopes)))
    return Y1, out


def _force_at(md, tau, tau_e, d_ref0):
    """Mesh md's state-independent force f and dk at tau (T, B) (profile force at tau_e)."""
    k, _ = _gms_value(md.gms, (), tau, md.periods)
    dk = k - md.k_mean
    f = dk * d_ref0[None]
    if md.exc is not None:
        f = f + _exc_force(md.exc, tau_e)
    if md.offset is not None:
        f = f + _table_lookup(md.offset, tau)
    return f, dk


def _combine(md, d_ref0, cells):
    """A mesh whose profile force is a hunting-period table looked up by the mesh phase and
    whose GMS has no jumps: its table gets dk d_ref (and the crowning offset) added, so f
    is one gather pair per sub-sample. Exact: the table's grid (n_per_mesh a multiple of
    the GMS table's points) holds every kink of the interpolated GMS."""
    from ..ode import PeriodicForce

    e = md.exc
    if isinstance(md.gms, BatchedGMS):
        n_g, P = md.gms.table.shape[-1] // md.gms.n_periods, md.gms.n_periods
    else:
        n_g, P = md.gms.shape[-1] // md.periods, md.periods
    if (not isinstance(e, PeriodicForce) or md.exc_nominal or md.exc_events or cells
            or e.n_per_mesh % n_g != 0 or (e.values.shape[-1] // e.n_per_mesh) % P != 0
            or (md.offset is not None and e.n_per_mesh % md.offset.shape[-1])):
        return md
    tau = jnp.arange(e.values.shape[-1], dtype=jnp.float64) / e.n_per_mesh
    B = e.values.shape[0]
    tt = jnp.broadcast_to(tau[:, None], (tau.shape[0], B))
    k, _ = _gms_value(md.gms, (), tt, md.periods)
    add = (k - md.k_mean) * d_ref0[None]
    if md.offset is not None:
        add = add + _table_lookup(md.offset, tt)
    e2 = eqx.tree_at(lambda z: z.values, e, e.values + add.T)
    return dataclasses.replace(md, exc=e2, combined=True)


def _with_fault_force(e, fault, B: int):
    """A batched excitation e (None, MeshExcitation or PeriodicForce) plus a tooth fault's
    displacement force (`gearjax.mesh.faults.FaultForce`, shared by the draws) as one
    batched `PeriodicForce` over lcm(e's period, the fault's) mesh periods, at the fault
    table's points per mesh (e keeps its lookup phase)."""
    from ..ode import PeriodicForce

    n = int(fault.n_per_mesh)
    P = fault.values.shape[-1] // n
    base = fault if fault.other is None else dataclasses.replace(fault, other=None)
    if e is None:
        vals = jnp.broadcast_to(base.values, (B, base.values.shape[-1]))
        return PeriodicForce(values=vals, n_per_mesh=n, lookup="mesh")
    H = int(e.hunting_period) if hasattr(e, "P") else e.values.shape[-1] // e.n_per_mesh
    L = H * P // math.gcd(H, P)
    tau = jnp.arange(L * n, dtype=jnp.float64) / n
    vals = jax.vmap(lambda ee: ee.force(tau))(e) + base.force(tau)[None]
    return PeriodicForce(values=vals, n_per_mesh=n, lookup=getattr(e, "lookup", "mesh"))


def _table_lookup(tab, tau, periods: int = 1):
    """Per-draw periodic table (B, n) over `periods` mesh periods at tau (T, B) (linear)."""
    n = tab.shape[-1]
    u = jnp.mod(tau, float(periods)) * (n / periods)
    fl = jnp.floor(u)
    i0 = wrap_index(fl.astype(jnp.int32), n)
    wg = u - fl
    return (1.0 - wg) * jnp.take_along_axis(tab.T, i0, 0) + wg * jnp.take_along_axis(tab.T, wrap_index(i0 + 1, n), 0)


# ------------------------------------------------------------------ diffrax pieces

class _EndpointInterpolation(diffrax.LocalLinearInterpolation):
    """Linear interpolation that returns the step's end state exactly at its end (the
    saved block outputs are the solver state at the block grid, so nothing is
    interpolated)."""

    def evaluate(self, t0, t1=None, left: bool = True):
        if t1 is not None:
            return super().evaluate(t0, t1, left)
        lin = super().evaluate(t0, None, left)
        at_end = t0 >= self.t1
        at_start = t0 <= self.t0
        return jax.tree_util.tree_map(lambda a, y0, y1: jnp.where(at_end, y1, jnp.where(at_start, y0, a)),
                                      lin, self.y0, self.y1)


class ModalTerm(diffrax.AbstractTerm):
    """The model in modal coordinates (module doc) for one batch: the draw-independent
    plan and the per-draw data. State y = (Y (2 n_active, B), block outputs (K, n_ch, B)).
    `vf` is the continuous vector field (exact table lookups); `ModalETDRK4` steps it."""

    plan: _Plan
    draws: _Draws
    st: _Static = eqx.field(static=True)

    def vf(self, t, y, args):
        Y, out = y
        pl, st, dr = self.plan, self.st, self.draws
        n_a = st.n_active
        q, p = Y[:n_a].astype(jnp.float64), Y[n_a:].astype(jnp.float64)
        t = jnp.asarray(t, jnp.float64)
        force = jnp.zeros_like(q)
        for j, md in enumerate(dr.meshes):
            tau_n = md.nu * t
            tau = tau_n + (pl.cph[j] * (pl.g[j] @ q + md.u_s0) if st.phase == "state" else 0.0)
            k, _ = _gms_value(md.gms, st.gms_cells[j], tau[None], md.periods)
            dk = k[0] - md.k_mean
            for r in (2 * j, 2 * j + 1):
                d = dr.d_ref[r] + dr.d_o[r] + pl.b[r] @ q
                force = force - pl.b[r][:, None] * (pl.kappa[r] * dk * d)[None]
            f = jnp.zeros_like(dk)
            if md.exc is not None:
                f = f + _exc_force(md.exc, (tau_n if md.exc_nominal else tau)[None])[0]
            if md.offset is not None:
                f = f + _table_lookup(md.offset, tau[None])[0]
            force = force - pl.b[2 * j][:, None] * f[None]
        acc = force - pl.w[:, None] ** 2 * q - pl.c[:, None] * p
        return jnp.concatenate([p, acc]).astype(Y.dtype), jnp.zeros_like(out)

    def contr(self, t0, t1, **kwargs):
        return t1 - t0

    def prod(self, vf, control):
        return jax.tree_util.tree_map(lambda v: v * control, vf)


def _unwrap(terms):
    """The ModalTerm inside diffrax's wrappers (forward time only)."""
    while not isinstance(terms, ModalTerm) and hasattr(terms, "term"):
        terms = terms.term
    if not isinstance(terms, ModalTerm):
        raise ValueError(f"ModalETDRK4 needs a ModalTerm, got {type(terms).__name__}")
    return terms


class ModalETDRK4(diffrax.AbstractSolver):
    """ETDRK4 in modal coordinates with exact state-independent forcing and located jumps
    (module doc), one step per block of output samples. Use with `ModalTerm`, `StepTo`
    on the block grid and `SaveAt(ts=block ends)`."""

    term_structure: ClassVar = ModalTerm
    interpolation_cls: ClassVar[Callable[..., diffrax.LocalLinearInterpolation]] = _EndpointInterpolation

    def order(self, terms):
        return 4

    def init(self, terms, t0, t1, y0, args):
        return None

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del solver_state, made_jump, t1
        term = _unwrap(terms)
        st = term.st
        Y = y0[0].astype(jnp.dtype(st.dtype))      # diffrax may hand the state back promoted

        def block(Yc, i):
            return _macro_step(term.plan, st, term.draws, t0 + i * (st.K / st.fs), Yc)

        Y1, out = jax.lax.scan(block, Y, jnp.arange(st.n_sb, dtype=jnp.float64))   # (n_sb, K, n_ch, B)
        out = out.reshape((st.n_sb * st.K,) + out.shape[2:])
        y1 = (Y1.astype(y0[0].dtype), out.astype(y0[1].dtype))
        return y1, None, dict(y0=y0, y1=y1), None, diffrax.RESULTS.successful

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)


# ------------------------------------------------------------------ the solver object

def _excited_modes(system: System) -> tuple:
    """Indices of the modes some mesh row excites (|Phi^T h| above 1e-10 of the largest, on
    the host); the others are never excited and the solver drops them."""
    Phi = np.asarray(system.modal_phi)
    bs = np.stack([Phi.T @ np.asarray(v) for m in system.meshes for v in (m.h0, m.h1)])
    mag = np.max(np.abs(bs), axis=0)
    return tuple(int(i) for i in np.nonzero(mag > 1e-10 * mag.max())[0])


def _channel_kinds(names: Sequence[str], lin: Sequence[str], system: System) -> tuple:
    out = []
    for nm in names:
        if nm in lin:
            out.append(("lin", nm))
        elif nm == "speed_in":
            out.append(("speed", int(system.motor_dof)))
        elif nm == "speed_out":
            out.append(("speed", int(system.brake_dof)))
        elif nm.startswith("mesh_force_"):
            out.append(("force", int(nm.rsplit("_", 1)[1])))
        elif nm.startswith("dte_"):
            out.append(("dte", int(nm.rsplit("_", 1)[1])))
        else:
            raise ValueError(f"channels: {nm!r} is not supported by the modal solver")
    return tuple(out)


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def excitation_has_jumps(exc) -> bool:
    """Whether a batched MeshExcitation's pair curves start or end at a nonzero force
    (spur pairs: yes; helical smooth-mode pairs grow from zero). Traced: assume yes."""
    if exc is None or not hasattr(exc, "P"):
        return False
    if not (_is_concrete(exc.P) and _is_concrete(exc.G)):
        return True
    P, G = np.asarray(exc.P), np.asarray(exc.G)
    ends = max(np.max(np.abs(P[..., [0, -1]])), np.max(np.abs(G[..., [0, -1]])))
    scale = max(np.max(np.abs(P)), np.max(np.abs(G)), 1e-300)
    return bool(ends > 1e-9 * scale)


def _tabulate(exc, n_per_mesh: int):
    """A batched MeshExcitation as batched `PeriodicForce` tables over its hunting period
    (traceable; the force is then one gather pair per evaluation)."""
    from ..ode import PeriodicForce

    return jax.vmap(lambda e: PeriodicForce.from_excitation(e, n_per_mesh))(exc)


class ModalSolver(eqx.Module):
    """The fast batched path of a `Simulator` (module doc): the same system, output grid
    and channels, solved by `ModalETDRK4` in diffrax.

    sim: a `Simulator` (its system, fs_hz, n_out, n_lead, channels, phase);
    steps_per_sample: ETDRK4 steps per output sample (default: in the state phase steps of
        at most 20 us, at least 1 per sample; in the nominal phase at most 10 us, at least 2
        per sample; at most 5 us and at least 4 per sample when the GMS table has jumps, spur
        pairs; docs/performance.md);
    n_sub: sub-samples per step of the state-independent force (even; default 8, and with
        the state phase's default steps of a jump-free mesh as many as keep them at most
        1.25 us apart: 16 at 50 kHz);
    block: output samples per block, over which the mesh phase is linearised (default 8;
        with GMS jumps at most 0.2 ms of samples: the jump times follow the straight line);
    blocks_per_step: blocks per diffrax step (default 32: 512 samples; fewer for short signals);
    dtype: "float64" (default) or "float32" (the chain's state, coefficients, outputs);
    phase: "state" or "nominal" (default: the simulator's);
    excitation_table: points per mesh of the hunting-period tables a `MeshExcitation`
        is turned into (one gather pair per value instead of four per pair in contact;
        "auto": 2048 for jump-free excitations with hunting periods up to 128 meshes,
        else None: the per-pair curves as given);
    max_speed_rps: the largest input speed of the static event bound (default 100).
    Validated on the host, before anything is computed.
    """

    plan: _Plan
    system: System
    rows: jnp.ndarray
    st: _Static = eqx.field(static=True)
    lin_names: tuple = eqx.field(static=True)
    max_speed_rps: float = eqx.field(static=True)
    excitation_table: Any = eqx.field(static=True)
    fault_forces: tuple = ()      # per mesh: the simulator's tooth-fault displacement force, or None
    oversample: int = eqx.field(static=True, default=1)   # the simulator's (`gearjax.dynamics.antialias`)
    n_out: int = eqx.field(static=True, default=0)        # output samples (at the simulator's fs_hz)
    filtered: tuple = eqx.field(static=True, default=())  # per channel: low-passed (accelerations)

    def __init__(self, sim, steps_per_sample: Optional[int] = None, n_sub: Optional[int] = None,
                 block: Optional[int] = None,
                 dtype: str = "float64",
                 phase: Optional[str] = None, excitation_table="auto", max_speed_rps: float = 100.0,
                 blocks_per_step: int = 32):
        from ..simulate import Simulator

        if not isinstance(sim, Simulator):
            raise ValueError(f"sim must be a Simulator, got {type(sim).__name__}")
        if sim.contact_loss:
            raise ValueError("contact_loss = True is not supported by the modal solver (the clipped mesh "
                             "force is not linear in the state); use the Simulator's own solver")
        if any(m.moving_load_centre for m in sim.system.meshes):
            raise ValueError("load_centre = 'moving' is not supported by the modal solver (its mesh coupling "
                             "is rank one along h0); use the Simulator's own solver")
        if any(m.angle is not None for m in sim.system.meshes):
            raise ValueError("faults: the group's through-face convention (FaceFault contact = 'bgu') turns the "
                             "mesh's line of action, which the modal solver (rank one along a fixed h0) does not "
                             "support; use the Simulator's own solver, or contact 'kept' or 'lost'")
        if sim.system.modal_c is None:
            raise ValueError("the simulator's system has no modal damping (modal_c); the modal solver "
                             "needs C diagonal in the modes of (K_mean, M)")
        system = sim.system
        cells = tuple(gms_jump_cells(m.gms) for m in system.meshes)
        q = int(getattr(sim, "oversample", 1))
        fs = float(sim.fs_hz) * q                  # the integration grid (`Simulator(oversample=q)`)
        jumps = any(cells)
        # a table over several mesh periods (a faulted tooth, `gearjax.mesh.faults`): the
        # cells within one period, with their increments per period
        cells = tuple(gms_jump_cells(m.gms, periods=int(getattr(m, "n_periods", 1))) for m in system.meshes)
        phase = sim.phase if phase is None else phase
        _checks.choice("phase", phase, PHASES)
        # default steps (scripts/accuracy_fast.py against ETDRK4 at 0.625 us, docs/performance.md):
        # a GMS with jumps (spur) moves the phase hardest: <= 5 us, 8 sub-samples. Else the force's
        # sub-samples set the accuracy, at most 1.25 us apart: 20 us steps (8 sub-samples of 2.5 us)
        # put the ten largest mesh harmonics of khk DIN 7 3.8 % off in the nominal phase. With 16
        # sub-samples of 1.25 us, 20 us steps are within 0.72 % in the state phase (khk, phm09) but
        # 2.0 % off in the nominal phase (khk), which keeps 10 us steps (0.52 %)
        default_sub = steps_per_sample is None and n_sub is None and not jumps and phase == "state"
        if steps_per_sample is None:
            steps_per_sample = (max(4, math.ceil(2e5 / fs - 1e-9)) if jumps else
                                max(1, math.ceil(5e4 / fs - 1e-9)) if phase == "state" else
                                max(2, math.ceil(1e5 / fs - 1e-9)))
        if n_sub is None:
            n_sub = max(8, 2 * math.ceil(8e5 / (2 * fs * steps_per_sample) - 1e-9)) if default_sub else 8
        if block is None:                # jumps: the phase's straight line over <= 0.2 ms (docs/performance.md)
            block = max(1, min(8, int(round(2e-4 * fs)))) if jumps else 8
        S = _checks.integer("steps_per_sample", steps_per_sample, 1, 1000)
        n_sub = _checks.integer("n_sub", n_sub, 2, 256)
        if n_sub % 2:
            raise ValueError(f"n_sub = {n_sub} is outside its valid range (even numbers in [2, 256])")
        block = _checks.integer("block", block, 1, 100_000)
        blocks_per_step = _checks.integer("blocks_per_step", blocks_per_step, 1, 100_000)
        _checks.choice("dtype", dtype, ("float64", "float32"))
        for j, m in enumerate(system.meshes):
            g = np.asarray(m.gms)
            if phase == "state" and float(g.min()) < 0.05 * float(g.mean()):
                raise ValueError(f"phase = 'state' is outside the modal solver's valid range for mesh {j}: its GMS "
                                 f"falls to {g.min() / g.mean():.3g} of its mean (a fault removes all contact), "
                                 f"where the block's phase linearisation fails (measured: 23 % RMS error); use "
                                 f"phase = 'nominal' or the Simulator's own solver")
        if excitation_table not in ("auto", None):
            excitation_table = _checks.integer("excitation_table", excitation_table, 8, 100_000)
        max_speed = _checks.number("max_speed_rps", max_speed_rps, 0.0, 1000.0, lo_open=True, unit="rps")
        meshes = system.meshes
        active = _excited_modes(system)
        h = 1.0 / (fs * S)
        n_ev = []
        for m in meshes:
            nu_max = 1.05 * max_speed * float(m.speed_ratio) * float(m.teeth_driver)
            if nu_max * h > 0.5:
                raise ValueError(f"max_speed_rps = {max_speed:g} is outside its valid range (0, "
                                 f"{0.5 / (1.05 * h * float(m.speed_ratio) * float(m.teeth_driver)):g}] rps at "
                                 f"fs_hz = {fs:g} with {S} steps per sample (half a mesh period per step)")
            n_ev.append(int(math.floor(nu_max * block / fs)) + 1)
        n_lead_f, n_out_f = (sim.n_lead_fine, sim.n_out_fine) if q > 1 else (sim.n_lead, sim.n_out)
        total = n_lead_f + n_out_f
        n_sb = max(1, min(int(blocks_per_step), int(math.ceil(total / block))))
        n_macro = int(math.ceil(total / (block * n_sb)))
        lin = tuple(sim.linear_channels)
        st = _Static(active=active, n_mesh=len(meshes), fs=fs, S=S, M=n_sub, K=block, n_sb=n_sb,
                     n_lead=int(n_lead_f),
                     n_out=int(n_out_f), n_macro=n_macro, phase=phase, dtype=dtype, gms_cells=cells,
                     n_events=tuple(n_ev), channels=_channel_kinds(sim.channel_names, lin, system),
                     slow=tuple(bool(v) for v in np.asarray(system.modal_omega)[np.asarray(active)] * (block / fs) < 1.0),
                     gms_periods=tuple(int(getattr(m, "n_periods", 1)) for m in meshes))
        self.st = st
        self.system = system
        self.rows = sim.rows
        self.lin_names = lin
        self.max_speed_rps = max_speed
        self.excitation_table = excitation_table
        self.plan = _build_plan(system, st, sim.rows, lin)
        self.fault_forces = tuple(getattr(sim, "fault_forces", ()) or (None,) * len(meshes))
        self.oversample = q
        self.n_out = int(sim.n_out)
        self.filtered = tuple(nm in lin for nm in sim.channel_names)

    # ---------------------------------------------------------------- variants
    def with_system(self, system: System) -> "ModalSolver":
        """The same solver on another system of the same structure (e.g. other damping:
        traceable, exact gradients)."""
        plan = _build_plan(system, self.st, self.rows, self.lin_names)
        return eqx.tree_at(lambda s: (s.system, s.plan), self, (system, plan))

    def aligned(self, system: System) -> System:
        """Another concrete system of the same structure (e.g. other rig stiffnesses) with
        its modes reordered so that the ones the meshes excite occupy this solver's active
        slots (host side; then `with_system` of it, or of a batch of them, is exact): the
        modes are sorted by frequency, and a change of the rig may move an excited mode
        past one that no mesh excites. ValueError if it excites more modes than this one."""
        n = system.modal_phi.shape[1]
        act = list(_excited_modes(system))
        slots = list(self.st.active)
        if len(act) > len(slots):
            raise ValueError(f"the system's meshes excite {len(act)} modes, this solver's {len(slots)}: "
                             f"not of the same structure")
        rest = [i for i in range(n) if i not in act]
        perm = np.empty(n, dtype=int)
        free = [i for i in range(n) if i not in slots[:len(act)]]
        perm[slots[:len(act)]] = act
        perm[free] = rest
        return eqx.tree_at(lambda s: (s.modal_omega, s.modal_phi, s.modal_c), system,
                           (system.modal_omega[perm], system.modal_phi[:, perm], system.modal_c[perm]))

    def with_damping(self, zeta, rig) -> "ModalSolver":
        """`with_system` for modal damping zeta (as `Simulator.with_damping`; rig: the train's)."""
        return self.with_system(with_damping(self.system, rig, zeta))

    @property
    def n_channels(self) -> int:
        return len(self.st.channels)

    def bytes_per_draw(self) -> int:
        """Memory a draw holds while its batch is solved [bytes]: the saved blocks of output
        (twice: before and after slicing) in the output dtype, and one block's working
        arrays (float64: sub-samples, stage values, increments)."""
        st = self.st
        item = 4 if st.dtype == "float32" else 8
        sig = 2 * item * self.n_channels * st.K * st.n_sb * st.n_macro
        work = 8 * st.K * st.S * ((st.M + 1) * (2 + st.n_mesh) + 4 * st.n_active + 12 * st.n_mesh)
        return int(sig + work)

    def table_points(self, excitations) -> tuple:
        """Points per mesh of the hunting-period table each excitation is turned into (None:
        used as given), resolving "auto" from the (concrete) excitations on the host."""
        excs = tuple(excitations) if excitations is not None else (None,) * self.st.n_mesh
        out = []
        for e in excs:
            n = self.excitation_table
            if e is None or not hasattr(e, "P"):
                n = None
            elif n == "auto":
                n = 2048 if (not excitation_has_jumps(e) and e.hunting_period <= 128) else None
            out.append(n)
        return tuple(out)

    def _resolve_excitations(self, excitations, points=None):
        excs = tuple(excitations) if excitations is not None else (None,) * self.st.n_mesh
        if len(excs) != self.st.n_mesh:
            raise ValueError(f"excitations: {len(excs)} given, the train has {self.st.n_mesh} meshes")
        points = self.table_points(excs) if points is None else points
        return tuple(e if n is None else _tabulate(e, n) for e, n in zip(excs, points))

    # ---------------------------------------------------------------- per-draw data
    def _draws(self, system: System, speeds, loads, excs, gms, exc_events):
        st = self.st
        B = speeds.shape[0]
        n = system.n
        omega = 2.0 * jnp.pi * speeds
        r = system.speed_ratio
        Fc = jnp.zeros((B, n)).at[:, system.brake_dof].add(-jnp.sign(r[system.brake_dof]) * loads)
        if system.damping_frame == "absolute":
            Fc = Fc - (system.C @ r)[None, :] * omega[:, None]
        Phi = system.modal_phi
        qs = (Fc @ Phi) / system.modal_omega[None, :] ** 2                 # (B, n) all modes
        us = qs @ Phi.T                                                    # (B, n)
        gms = tuple(gms) if gms is not None else (None,) * st.n_mesh
        meshes, e_mean, ds_rows = [], [], []
        K0 = jnp.broadcast_to(system.K0, (B, n, n))
        rhs = Fc
        for j, m in enumerate(system.meshes):
            e = excs[j]
            table, offset, k_mean = m.gms, None, m.k_mean
            if m.crown is not None:             # crowned: the loaded GMS and offset per draw's load
                loaded = jax.vmap(m.at_load)(loads)
                c = st.gms_cells[j]
                cells = jnp.broadcast_to(jnp.asarray(c if c else (-1,), jnp.int32), (B, max(1, len(c))))
                table = BatchedGMS(table=loaded.gms, cells=cells)
                offset = loaded.offset
                k_mean = jnp.mean(m.gms) if m.k_lin is None else m.k_lin
            if gms[j] is not None:
                if not isinstance(gms[j], BatchedGMS):
                    raise ValueError(f"gms[{j}] must be a BatchedGMS (BatchedGMS.from_tables(tables))")
                table = gms[j]
            ev = exc_events[j] if exc_events is not None else excitation_has_jumps(e)
            meshes.append(_MeshDraw(nu=speeds * float(m.speed_ratio) * float(m.teeth_driver),
                                    u_s0=us[:, m.phase_dof], gms=table, k_mean=k_mean, offset=offset, exc=e,
                                    exc_events=bool(ev) and hasattr(e, "P"),
                                    exc_nominal=e is not None and getattr(e, "lookup", "mesh") == "nominal",
                                    periods=int(getattr(m, "n_periods", 1))))
            ds_rows += [us @ m.h0, us @ m.h1]
            em = _exc_mean(e, B)
            if offset is not None:
                em = em + jnp.mean(offset, -1)
            e_mean.append(em)
            # static equilibrium at t = 0 (as `ode.static_equilibrium`: tau0 = 0)
            k0 = table.table[:, 0] if isinstance(table, BatchedGMS) else jnp.broadcast_to(table[0], (B,))
            K0 = K0 + k0[:, None, None] * m.structure()[None]
            f0 = jnp.zeros(B)
            if e is not None:
                f0 = f0 + _exc_force(e, jnp.zeros((1, B)))[0]
            if offset is not None:
                f0 = f0 + offset[:, 0]
            rhs = rhs - f0[:, None] * m.h0[None, :]
        x0 = jnp.linalg.solve(K0, rhs[..., None])[..., 0]                  # (B, n)
        # the reference compression of the dk split: static response to the load and to the
        # mean profile-error force (with DIN 7 slope deviations the larger of the two); the
        # tilt rows keep all of theirs in the chain (their static share is negligible)
        Fr = Fc - sum(em[:, None] * m.h0[None, :] for em, m in zip(e_mean, system.meshes))
        ur = ((Fr @ Phi) / system.modal_omega[None, :] ** 2) @ Phi.T
        d_ref = jnp.stack([ur @ v for m in system.meshes for v in (m.h0, jnp.zeros_like(m.h1))])
        act = np.asarray(st.active)
        q0 = (x0 * system.mass[None, :]) @ Phi[:, act] - qs[:, act]
        Y0 = jnp.concatenate([q0.T, jnp.zeros_like(q0.T)]).astype(jnp.dtype(st.dtype))
        d_s = jnp.stack(ds_rows)
        c0 = []
        for kind, arg in st.channels:
            if kind == "speed":
                c0.append(speeds * r[arg])
            elif kind == "dte":
                c0.append(d_s[2 * arg])
            elif kind == "force":
                c0.append(system.meshes[arg].k_mean * d_s[2 * arg])
            else:
                c0.append(jnp.zeros(B))
        meshes = [_combine(md, d_ref[2 * j], st.gms_cells[j]) for j, md in enumerate(meshes)]
        return _Draws(meshes=tuple(meshes), d_ref=d_ref, d_o=d_s - d_ref, c0=jnp.stack(c0)), Y0

    # ---------------------------------------------------------------- core (pure)
    def __call__(self, speed_rps, load_nm, excitations=None, gms=None, exc_events=None):
        """Signals (B, n_channels, n_out) of a batch: pure and traceable (jit/grad).

        speed_rps, load_nm: (B,) [rps], [N m]; excitations: one batched `MeshExcitation`
        or `PeriodicForce` per mesh (or None: ideal gears); gms: optional per-mesh
        `BatchedGMS` (per-draw stiffness tables); exc_events: optional per-mesh flags
        (static) for the located profile-force jumps (default: detected, or assumed when
        the tables are traced)."""
        st = self.st
        system = self.system
        speeds = jnp.atleast_1d(jnp.asarray(speed_rps, jnp.float64))
        loads = jnp.broadcast_to(jnp.asarray(load_nm, jnp.float64), speeds.shape)
        speeds = eqx.error_if(speeds, speeds > self.max_speed_rps,
                              "speed_rps exceeds the ModalSolver's max_speed_rps (event bound)")
        excs = self._resolve_excitations(excitations)
        B = speeds.shape[0]
        if any(f is not None for f in self.fault_forces):
            if exc_events is None:
                exc_events = tuple(excitation_has_jumps(e) for e in excs)
            exc_events = tuple(bool(ev) and f is None for ev, f in zip(exc_events, self.fault_forces))
            excs = tuple(e if f is None else _with_fault_force(e, f, B) for e, f in zip(excs, self.fault_forces))
        draws, Y0 = self._draws(system, speeds, loads, excs, gms, exc_events)
        dt = jnp.dtype(st.dtype)
        K = st.K * st.n_sb                                                  # samples per diffrax step
        term = ModalTerm(plan=self.plan, draws=draws, st=st)
        grid = jnp.arange(st.n_macro + 1, dtype=jnp.float64) * (K / st.fs)
        first = st.n_lead // K
        saveat = diffrax.SaveAt(ts=grid[first + 1:], fn=lambda t, y, args: y[1])
        out0 = jnp.zeros((K, len(st.channels), B), dt)
        sol = diffrax.diffeqsolve(term, ModalETDRK4(), t0=0.0, t1=grid[-1], dt0=None, y0=(Y0, out0),
                                  saveat=saveat, stepsize_controller=diffrax.StepTo(ts=grid),
                                  adjoint=diffrax.RecursiveCheckpointAdjoint(), max_steps=st.n_macro)
        ys = sol.ys                                                        # (n_save, K, n_ch, B)
        sig = jnp.transpose(ys, (3, 2, 0, 1)).reshape(B, len(st.channels), -1)
        a = st.n_lead - first * K
        sig = sig[:, :, a:a + st.n_out] + draws.c0.T[:, :, None]
        sig = decimate_centred(sig, self.oversample, self.filtered, self.n_out)
        return sig.astype(dt)   # (diffrax promotes the saved state to float64)

    def check_inputs(self, speed_rps, load_nm, excitations=None) -> tuple:
        """Host-side validation of a batch: (speeds (B,), loads (B,)) as numpy arrays."""
        speeds = np.atleast_1d(np.asarray(speed_rps, dtype=float))
        if speeds.ndim != 1 or speeds.size == 0:
            raise ValueError(f"speed_rps must be a non-empty 1-D array, got shape {speeds.shape}")
        loads = np.broadcast_to(np.asarray(load_nm, dtype=float), speeds.shape)
        bad = ~np.isfinite(speeds) | (speeds <= 0) | (speeds > self.max_speed_rps)
        if np.any(bad):
            raise ValueError(f"speed_rps = {float(speeds[bad][0])!r} is outside its valid range "
                             f"(0, {self.max_speed_rps:g}] rps (ModalSolver max_speed_rps)")
        bad = ~np.isfinite(loads) | (loads < 0) | (loads > 1e6)
        if np.any(bad):
            raise ValueError(f"load_nm = {float(loads[bad][0])!r} is outside its valid range [0, 1000000.0] N m")
        if excitations is not None:
            excs = tuple(excitations)
            if len(excs) != self.st.n_mesh:
                raise ValueError(f"excitations: {len(excs)} given, the train has {self.st.n_mesh} meshes")
            for j, e in enumerate(excs):
                if e is not None:
                    lead = jax.tree_util.tree_leaves(e)[0].shape[0]
                    if lead != speeds.size:
                        raise ValueError(f"excitations[{j}] has {lead} draws, speed_rps has {speeds.size}")
        return speeds, np.array(loads)

    def resolve_tables(self, excitations) -> tuple:
        """The batched excitations with the tables this solver looks them up in: which
        tables is decided on the host (`table_points`), their values built in a jitted
        call of their own."""
        return _resolve_jit(self, tuple(excitations), self.table_points(excitations))

    def run_batch(self, speed_rps, load_nm, excitations=None, gms=None):
        """Validated (host side) and jitted `__call__`: (B, n_channels, n_out) array."""
        speeds, loads = self.check_inputs(speed_rps, load_nm, excitations)
        excs = tuple(excitations) if excitations is not None else None
        ev = tuple(excitation_has_jumps(e) for e in excs) if excs is not None else None
        if excs is not None:
            excs = self.resolve_tables(excs)
        return _modal_jit(self, jnp.asarray(speeds), jnp.asarray(loads), excs, gms, ev)


@eqx.filter_jit
def _resolve_jit(solver, excitations, points):
    return solver._resolve_excitations(excitations, points)


@eqx.filter_jit
def _modal_jit(solver, speeds, loads, excitations, gms, exc_events):
    return solver(speeds, loads, excitations, gms, exc_events)


def fast_run_batch(sim, speed_rps, load_nm, excitations=None, gms=None, **options):
    """`Simulator.run_batch` through the modal solver: (B, n_channels, n_out) array.

    options: those of `ModalSolver`. Chunk-friendly: a chunk of draws is one call (the
    compiled code is reused for chunks of the same size); memory per draw:
    `ModalSolver(sim).bytes_per_draw()`."""
    return ModalSolver(sim, **options).run_batch(speed_rps, load_nm, excitations, gms)
