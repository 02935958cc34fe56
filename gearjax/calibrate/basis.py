"""Basis simulations and their statistics (spectra, for powers and order amplitudes).

With `phase="nominal"` the model is linear time-varying in (1, load, profile errors),
so a signal is an exact superposition of basis responses solved once per damping value:
b0 (no load, no errors: the drag of the modal damping on the rigid rotation), b1 (1 N m,
no errors) and one per error term (unit scale, no load), all for the same profile-error
draws at every speed (common random numbers: `gearjax.random.draw_keys(seed, range(draws))`).
Each basis response contains b0, so a combination with load L and error scales s_k is
y = b0 + sum_k c_k (b_k - b0), i.e. coefficients (1 - sum c, c_1, ...) on (b0, b1, ...).
b0 and b1 have no profile errors, so they are the same for every draw: each is solved
once per speed (2 + D x terms solves per speed, not D x (2 + terms)) and its spectrum
repeated over the draws (`Basis.rows`).

The statistics of a solve are the rFFT spectra X of the basis responses (`Spectra`),
from which the loss takes what it needs for any linear transmission path H(f) of the
record (circular: the record is treated as one period, as the FFT does; H = 1 without a
path): the mean-removed power of a combination c is sum_f w_f |H_f sum_a c_a X_a,f|^2
(Parseval; w: the one-sided weights of `gearjax._interp.rfft_power_weights` / n^2, zero
outside `band_hz`), and its amplitude at input-shaft order K is the Hann-windowed
projection sum_t y_t E_t, E_t = hann_t exp(-2 pi i K f_in t) 2 / sum(hann) (Harris, Proc.
IEEE 66 (1978), coherent gain 1/2), of the filtered record y = irfft(H X): written in the
frequency domain, sum_k (H_k Y_k L+_k + conj(H_k Y_k) L-_k) with L+ = ifft(E), L- =
fft(E) / n on the bins of the negative frequencies (none at DC and Nyquist), exact.

What the loss evaluates many times per solve (the inner fits) is reduced once per solve
(`Spectra`'s constructor): the draw-mean Gram per bin, Q_ab,f = w_f mean_d Re(X_a,f
conj(X_b,f)), so that the band power of c through H is sum_ab c_a c_b sum_f |H_f|^2 Q_ab,f
(no per-draw spectra of the combination), and the spectra at the bins where some order line
has weight (`line_bins`: above 1e-12 of the largest; 3 bins per order and speed when the
order's frequency times the record length is an integer, the Hann window's three bins;
every bin otherwise), where the amplitudes are evaluated. PHM09 (6 orders at 3 speeds, 0.1 s
at 40 kHz): 47 of 2001 bins (neighbouring lines share some); its timing: docs/calibration.md.
"""
from __future__ import annotations

import dataclasses
from typing import Optional

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._interp import rfft_power_weights
from ..dynamics.simulate import Simulator
from ..random import draw_keys
from .parameters import zeta_per_mode

__all__ = ["Basis", "Spectra", "build_basis", "power_weights", "line_bins", "basis_stats", "basis_stats_vjp"]


def power_weights(n: int, fs_hz: float, band: Optional[tuple] = None) -> np.ndarray:
    """Weights w / n^2 of |rfft(x)|^2 giving the mean-removed (band) power of x (n,)."""
    return rfft_power_weights(n, fs_hz, band, dc=0.0) / n ** 2


def order_projections(speeds, orders, n: int, fs_hz: float) -> np.ndarray:
    """(S, n, max(1, O)) Hann-windowed projections: sum_t x_t E_t is the amplitude of x
    at order K x speed (amplitude-normalised: 2 / sum(hann))."""
    t = np.arange(n) / fs_hz
    hann = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / n)
    E = np.zeros((len(speeds), n, max(1, len(orders))), complex)
    for i, s in enumerate(speeds):
        for o, k in enumerate(orders):
            E[i, :, o] = hann * np.exp(-2j * np.pi * k * s * t) * 2.0 / hann.sum()
    return E


def line_spectra(E: np.ndarray) -> tuple:
    """(L+, L-), each (S, max(1, O), n // 2 + 1): the projections E (S, n, O) on the rFFT
    bins, sum_t y_t E_t = sum_k Re-linear (X_k L+_k + conj(X_k) L-_k), X = rfft(y) (module
    doc)."""
    n = E.shape[1]
    F = n // 2 + 1
    Lp = np.fft.ifft(E, axis=1)[:, :F]                   # sum_t E_t e^{+2 pi i k t / n} / n
    Lm = np.fft.fft(E, axis=1)[:, :F] / n                # the bin n - k, for the conjugate half
    Lm[:, 0] = 0.0
    if n % 2 == 0:
        Lm[:, -1] = 0.0
    return np.moveaxis(Lp, 1, 2), np.moveaxis(Lm, 1, 2)


# Line weights below this fraction of the largest are left out of the amplitudes (`line_bins`).
LINE_CUT = 1e-12


def line_bins(lines_pos, lines_neg) -> tuple:
    """The rFFT bins where some line of (L+, L-) (S, O, F) has a weight above LINE_CUT of the
    largest (module doc); (0,) when there are no lines."""
    m = np.max(np.abs(np.asarray(lines_pos)) + np.abs(np.asarray(lines_neg)), axis=(0, 1))
    if not m.max() > 0:
        return (0,)
    return tuple(int(i) for i in np.flatnonzero(m > LINE_CUT * m.max()))


def _reduce(X, weights, bins: tuple):
    """(Q (S, C, nb, nb, F), X at bins (S, D, nb, C, K)) of spectra X (S, D, nb, C, F):
    Q_ab,f = w_f mean_d Re(X_a,f conj(X_b,f)) (module doc)."""
    re, im = jnp.real(X), jnp.imag(X)
    Q = (jnp.einsum("sdacf,sdbcf->scabf", re, re) + jnp.einsum("sdacf,sdbcf->scabf", im, im)) / X.shape[1]
    return Q * weights, X[..., jnp.asarray(bins, dtype=int)]


class Spectra(eqx.Module):
    """The statistics of a basis solve: X (S, D, nb, C, F) rFFT spectra of the responses,
    and the constants that turn them into powers and order amplitudes (module doc):
    weights (F,), lines_pos / lines_neg (S, max(1, O), F), freq_hz (F,); reduced once for
    the loss (module doc): gram (S, C, nb, nb, F), X_lines (S, D, nb, C, K) and the lines at
    the K bins `bins` (default `line_bins` of the lines), lines_pos_k / lines_neg_k."""

    X: jax.Array
    weights: jax.Array
    lines_pos: jax.Array
    lines_neg: jax.Array
    freq_hz: jax.Array
    gram: jax.Array
    X_lines: jax.Array
    lines_pos_k: jax.Array
    lines_neg_k: jax.Array
    n_samples: int = eqx.field(static=True)
    bins: tuple = eqx.field(static=True)

    def __init__(self, X, weights, lines_pos, lines_neg, freq_hz, n_samples: int, bins: Optional[tuple] = None):
        self.X, self.weights, self.freq_hz = X, weights, freq_hz
        self.lines_pos, self.lines_neg = lines_pos, lines_neg
        self.n_samples = int(n_samples)
        self.bins = line_bins(lines_pos, lines_neg) if bins is None else tuple(bins)
        b = jnp.asarray(self.bins, dtype=int)
        self.gram, self.X_lines = _reduce(X, weights, self.bins)
        self.lines_pos_k, self.lines_neg_k = lines_pos[..., b], lines_neg[..., b]

    def _path(self, H):
        if self.n_samples % 2 == 0:                                     # a real signal's Nyquist bin
            H = H.at[:, -1].set(jnp.real(H[:, -1]))
        return H

    def moments(self, c, speed_index, H=None, orders=None):
        """Band power (P, C), draw-averaged, and complex order amplitudes (P, D, C, O) of the
        combinations c (P, nb) at the points' speeds (P,) through the path H (C, F) (None:
        H = 1); orders: positions of the orders to compute (default all; () none:
        amplitudes None)."""
        H = None if H is None else self._path(H)
        G = self.gram.sum(-1) if H is None else jnp.einsum("scabf,cf->scab", self.gram, jnp.abs(H) ** 2)
        power = jnp.einsum("pa,pcab,pb->pc", c, G[speed_index], c)
        if orders is not None and not orders:
            return power, None
        Y = jnp.einsum("pa,pdack->pdck", c.astype(jnp.complex128), self.X_lines[speed_index])
        if H is not None:
            Y = Y * H[:, jnp.asarray(self.bins, dtype=int)][None, None]
        lp, lm = self.lines_pos_k[speed_index], self.lines_neg_k[speed_index]
        if orders is not None:
            o = jnp.asarray(orders, dtype=int)
            lp, lm = lp[:, o], lm[:, o]
        return power, _line_amplitudes(Y, lp[:, None, None], lm[:, None, None])

    def at_speeds(self, index) -> "Spectra":
        """The statistics at the speeds `index` (positions along S): what a basis of only
        those speeds gives (same draws, same solves), e.g. for a problem that leaves
        speeds out (`gearjax.calibrate.scan.scan_geometry`'s `subsets`)."""
        i = jnp.asarray(index, dtype=int)
        fields = lambda s: (s.X, s.lines_pos, s.lines_neg, s.gram, s.X_lines, s.lines_pos_k, s.lines_neg_k)  # noqa: E731
        return eqx.tree_at(fields, self, tuple(a[i] for a in fields(self)))

    def projections(self):
        """(S, D, C, nb, max(1, O)) complex order amplitudes of each basis response (H = 1)."""
        Y = jnp.moveaxis(self.X, 2, 3)                                  # (S, D, C, nb, F)
        return _line_amplitudes(Y, self.lines_pos[:, None, None, None], self.lines_neg[:, None, None, None])


def _line_amplitudes(Y, lines_pos, lines_neg):
    """(..., O) order amplitudes of spectra Y (..., F) on the rFFT bins (module doc);
    lines (..., O, F), broadcast against Y's leading axes."""
    return (jnp.einsum("...f,...Of->...O", Y, lines_pos)
            + jnp.einsum("...f,...Of->...O", jnp.conj(Y), lines_neg))


class Basis(eqx.Module):
    """Basis solves of a calibration (a pytree: jitted functions of it are compiled once
    per structure). shape = (S speeds, D draws, nb basis responses, C channels); the
    solves are the distinct responses (module doc), rows maps them onto that layout."""

    sim: Simulator
    excitations: tuple                    # per stage, leading axis R: the distinct solves
    speed: jax.Array                      # (R,) [rps]
    load: jax.Array                       # (R,) [N m]
    rows: jax.Array                       # (S * D * nb,) int: the solve of each (speed, draw, basis)
    weights: jax.Array                    # (n_out // 2 + 1,) power weights
    lines_pos: jax.Array                  # (S, max(1, O), n_out // 2 + 1) complex (`line_spectra`)
    lines_neg: jax.Array
    freq_hz: jax.Array                    # (n_out // 2 + 1,) [Hz]
    shape: tuple = eqx.field(static=True)
    n_modes: int = eqx.field(static=True)
    bins: tuple = eqx.field(static=True)                    # `line_bins` of the lines

    @property
    def solves(self) -> int:
        """Single-draw simulations per evaluation of the statistics."""
        return int(self.speed.shape[0])

    def spectra(self, damping):
        """(S, D, nb, C, F) rFFT of the basis responses for the damping group values (k,) (pure)."""
        return _spectra(self.sim, self.excitations, self.speed, self.load, self.rows, damping, self.shape,
                        self.n_modes)

    def wrap(self, X) -> Spectra:
        """The `Spectra` of spectra X of this basis."""
        return Spectra(X=X, weights=self.weights, lines_pos=self.lines_pos, lines_neg=self.lines_neg,
                       freq_hz=self.freq_hz, n_samples=self.sim.n_out, bins=self.bins)

    def stats(self, damping) -> Spectra:
        """The `Spectra` of the basis for the damping group values (k,) (pure)."""
        return self.wrap(self.spectra(damping))


def _spectra(sim, excitations, speed, load, rows, damping, shape, n_modes):
    sim = sim.with_damping(zeta_per_mode(damping, n_modes))
    y = sim.solver(speed, load, excitations)                                    # (R, C, n): the method's solve
    return jnp.fft.rfft(y, axis=-1)[rows].reshape(*shape, -1)


# The jitted solves take only what the solves need: problems that differ in their orders,
# band or targets share one compiled program.
_spectra_jit = eqx.filter_jit(_spectra)


def _stats_arrays(sim, excitations, speed, load, rows, damping, shape, n_modes, weights, bins):
    """(X, Q, X at bins): the arrays of `Spectra` that depend on the damping."""
    X = _spectra(sim, excitations, speed, load, rows, damping, shape, n_modes)
    return (X, *_reduce(X, weights, bins))


@eqx.filter_jit
def _spectra_vjp(sim, excitations, speed, load, rows, damping, shape, n_modes, weights, bins, cotangent):
    f = lambda d: _stats_arrays(sim, excitations, speed, load, rows, d, shape, n_modes, weights, bins)  # noqa: E731
    return jax.vjp(f, damping)[1](cotangent)[0]


@eqx.filter_jit
def _spectra_jvp_dot(sim, excitations, speed, load, rows, damping, shape, n_modes, weights, bins, cotangent):
    """`_spectra_vjp` by one JVP per damping group (k,): <cotangent, d stats / d damping_j>,
    the real part of the products as JAX's cotangents of complex values are defined."""
    sim = sim.with_adjoint(diffrax.ForwardMode())
    f = lambda d: _stats_arrays(sim, excitations, speed, load, rows, d, shape, n_modes, weights, bins)  # noqa: E731

    def along(e):
        t = jax.jvp(f, (damping,), (e,))[1]
        return sum(jnp.sum(jnp.real(c * ti)) for c, ti in zip(cotangent, t))
    return jax.lax.map(along, jnp.eye(damping.shape[0], dtype=damping.dtype))


def basis_stats(basis: Basis, damping) -> Spectra:
    """`Basis.stats`, the solves jitted."""
    return basis.wrap(_spectra_jit(basis.sim, basis.excitations, basis.speed, basis.load, basis.rows, damping,
                                   basis.shape, basis.n_modes))


# Up to this many damping groups `basis_stats_vjp` runs in forward mode, one JVP of the solves
# per group (diffrax.ForwardMode); above it, one reverse-mode VJP, whose cost does not grow with
# the groups. PHM09 (12 solves, one group; `benchmarks/bench_calibration.py`): the JVP 4.9 s
# steady, compiled in 24 s, against the VJP's 9.4 s and 33 s (two JVPs would cost as much).
# Each way is checked against finite differences: one group in tests/test_calibrate.py, two in
# tests/test_calibrate_geometry.py.
FORWARD_MAX_GROUPS = 1


def basis_stats_vjp(basis: Basis, damping, cotangent: Spectra):
    """Vector-Jacobian product of `Basis.stats` w.r.t. the damping values (k,) (through the
    spectra and their reduction, `Spectra`): forward mode for k <= FORWARD_MAX_GROUPS,
    reverse mode above."""
    forward = damping.shape[0] <= FORWARD_MAX_GROUPS and basis.sim.method.supports("forward_mode")
    f = _spectra_jvp_dot if forward else _spectra_vjp
    return f(basis.sim, basis.excitations, basis.speed, basis.load, basis.rows, damping, basis.shape,
             basis.n_modes, basis.weights, basis.bins, (cotangent.X, cotangent.gram, cotangent.X_lines))


def _unit_scales(split_terms: bool) -> tuple:
    """(f_Ha, f_f, random) scales of the error basis responses."""
    return ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)) if split_terms else ((1.0, 1.0, 1.0),)


def build_basis(sim: Simulator, speeds, spec, draws: int, seed: int, split_terms: bool,
                band_hz: Optional[tuple] = None, orders: tuple = ()) -> Basis:
    """The basis of `sim` (phase "nominal") at the given speeds for `draws` draws of the
    profile errors of `spec` (its scales replaced by the unit scales of each term)."""
    if sim.phase != "nominal":
        raise ValueError(f"phase = {sim.phase!r}: the basis needs a Simulator with phase='nominal'")
    if spec.is_ideal:
        raise ValueError("grade = 0 (ideal gears) has no profile errors to scale; give a grade >= 1")
    keys = draw_keys(seed, np.arange(draws))
    terms = [sim.draw_excitations(keys, dataclasses.replace(spec, scale_f_Ha=a, scale_f_f=b, scale_random=c))
             for a, b, c in _unit_scales(split_terms)]
    T, S = len(terms), len(speeds)
    nb = 2 + T                                                      # b0, b1, error terms
    one = lambda e, d: jax.tree_util.tree_map(lambda a: a[d:d + 1], e)  # noqa: E731   draw d, kept as an axis
    # the distinct solves of a speed: b0 and b1 (no errors: any draw's zero excitation), then
    # each draw's error terms (draw-major); the same at every speed
    solves = [[one(e.scaled(0.0), 0) for e in terms[0]]] * 2 + [[one(e, d) for e in terms[t]]
                                                               for d in range(draws) for t in range(T)]
    R = len(solves)

    def stack(*leaves):                                            # R x (1, ...) -> (S * R, ...)
        a = jnp.concatenate(leaves, axis=0)
        return jnp.broadcast_to(a[None], (S,) + a.shape).reshape((S * R,) + a.shape[1:])

    exc = tuple(jax.tree_util.tree_map(stack, *[b[j] for b in solves]) for j in range(len(terms[0])))
    load = np.array([0.0, 1.0] + [0.0] * (R - 2))
    rows = np.array([s * R + (a if a < 2 else 2 + d * T + a - 2) for s in range(S) for d in range(draws)
                     for a in range(nb)])
    lp, lm = line_spectra(order_projections(speeds, orders, sim.n_out, sim.fs_hz))
    return Basis(sim=sim, excitations=exc, speed=jnp.repeat(jnp.asarray(speeds, jnp.float64), R),
                 load=jnp.tile(jnp.asarray(load), S), rows=jnp.asarray(rows),
                 weights=jnp.asarray(power_weights(sim.n_out, sim.fs_hz, band_hz)),
                 lines_pos=jnp.asarray(lp), lines_neg=jnp.asarray(lm),
                 freq_hz=jnp.asarray(np.fft.rfftfreq(sim.n_out, 1.0 / sim.fs_hz)),
                 shape=(S, draws, nb, len(sim.channel_names)), n_modes=len(sim.natural_frequencies_hz),
                 bins=line_bins(lp, lm))
