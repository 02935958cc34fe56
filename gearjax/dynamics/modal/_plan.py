"""The modal solver's static configuration and draw-independent plan: `_Static` (active
modes, grid, steps and sub-samples, event bounds, channels; hashed into the compiled
program) and `_Plan` (traceable functions of the System: the modes' propagators, the
ETDRK4 weights on the rank-R rows, the first-order hold of the state-independent force
and its events' tail sums, the output rows), built by `_build_plan`.
"""
from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..assembly import System
from ..etdrk4 import _block_fn
from ._algebra import _force_col, _mv


#: mesh-phase models of the modal solver (package doc)
PHASES = ("state", "nominal")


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
