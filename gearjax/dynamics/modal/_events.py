"""GMS tables and their engagement jumps: the jump cells of a periodic table (a pair
entering or leaving, `gms_jump_cells`, host side), per-draw tables (`BatchedGMS`), the
cells and their increments at trace time (`_Jumps`), the table's value (`_gms_value`,
`_table_lookup`) and its ramps as jumps at the cells' centres (`_jump_model`), and the
crossings of a mesh phase within a block that place the events in the steps.
"""
from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ... import _checks
from ..._interp import periodic_interp, wrap, wrap_index, wrap_int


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


def _place_steps(i, valid, v, n_steps):
    """Event values v (C, E, B) put in their steps i (E, B) (the valid ones) and summed over
    the events: (n_steps, C, B). A scatter-add reads each value once; a product with one-hot
    step weights let XLA fuse v's computation into it and redo it for every step (the
    modal solver's spur blocks ran 5x slower so)."""
    C, E, B = v.shape
    upd = jnp.transpose(jnp.where(valid[None], v, 0.0), (1, 2, 0))            # (E, B, C)
    b = jnp.broadcast_to(jnp.arange(B)[None], i.shape)
    return jnp.zeros((n_steps, C, B), v.dtype).at[i, :, b].add(upd)


def _table_lookup(tab, tau, periods: int = 1):
    """Per-draw periodic table (B, n) over `periods` mesh periods at tau (T, B) (linear)."""
    n = tab.shape[-1]
    u = jnp.mod(tau, float(periods)) * (n / periods)
    fl = jnp.floor(u)
    i0 = wrap_index(fl.astype(jnp.int32), n)
    wg = u - fl
    return (1.0 - wg) * jnp.take_along_axis(tab.T, i0, 0) + wg * jnp.take_along_axis(tab.T, wrap_index(i0 + 1, n), 0)
