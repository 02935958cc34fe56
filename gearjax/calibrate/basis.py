"""Basis simulations and their statistics (Gram matrices, order projections).

With `phase="nominal"` the model is linear time-varying in (1, load, profile errors),
so a signal is an exact superposition of basis responses solved once per damping value:
b0 (no load, no errors: the drag of the modal damping on the rigid rotation), b1 (1 N m,
no errors) and one per error term (unit scale, no load), all for the same profile-error
draws at every speed (common random numbers: `gearjax.random.draw_keys(seed, range(draws))`).
Each basis response contains b0, so a combination with load L and error scales s_k is
y = b0 + sum_k c_k (b_k - b0), i.e. coefficients (1 - sum c, c_1, ...) on (b0, b1, ...).

The mean-removed power of a combination c is c^T G c with the Gram matrix
G_ab = sum_f w_f Re(B_a,f conj B_b,f) / n^2 of the rFFT of the basis (Parseval; w: the
one-sided weights of `gearjax._interp.rfft_power_weights`, zero outside `band_hz`);
the amplitude at input-shaft order K is |c^T P| with P the Hann-windowed projections of
the basis on exp(-2 pi i K f_in t) (Harris, Proc. IEEE 66 (1978), coherent gain 1/2).
"""
from __future__ import annotations

import dataclasses
from typing import Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._interp import rfft_power_weights
from ..dynamics.simulate import Simulator
from ..random import draw_keys
from .parameters import zeta_per_mode

__all__ = ["Basis", "build_basis", "power_weights", "basis_stats", "basis_stats_vjp"]


def power_weights(n: int, fs: float, band: Optional[tuple] = None) -> np.ndarray:
    """Weights w / n^2 of |rfft(x)|^2 giving the mean-removed (band) power of x (n,)."""
    return rfft_power_weights(n, fs, band, dc=0.0) / n ** 2


def order_projections(speeds, orders, n: int, fs: float) -> np.ndarray:
    """(S, n, max(1, O)) Hann-windowed projections: sum_t x_t E_t is the amplitude of x
    at order K x speed (amplitude-normalised: 2 / sum(hann))."""
    t = np.arange(n) / fs
    hann = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / n)
    E = np.zeros((len(speeds), n, max(1, len(orders))), complex)
    for i, s in enumerate(speeds):
        for o, k in enumerate(orders):
            E[i, :, o] = hann * np.exp(-2j * np.pi * k * s * t) * 2.0 / hann.sum()
    return E


class Basis(eqx.Module):
    """Basis solves of a calibration (a pytree: jitted functions of it are compiled once
    per structure). shape = (S speeds, D draws, nb basis responses, C channels)."""

    sim: Simulator
    excitations: tuple                    # per stage, leading axis S * D * nb (basis fastest)
    speed: jax.Array                      # (S * D * nb,) [rps]
    load: jax.Array                       # (S * D * nb,) [N m]
    weights: jax.Array                    # (n_out // 2 + 1,) power weights
    projections: jax.Array                # (S, n_out, max(1, O)) complex
    shape: tuple = eqx.field(static=True)
    n_modes: int = eqx.field(static=True)

    @property
    def solves(self) -> int:
        """Single-draw simulations per evaluation of the statistics."""
        s, d, nb, _ = self.shape
        return s * d * nb

    def stats(self, damping):
        """G (S, D, C, nb, nb) power Gram matrices and P (S, D, C, nb, max(1, O)) complex
        order projections of the basis for the damping group values (k,) (pure)."""
        sim = self.sim.with_damping(zeta_per_mode(damping, self.n_modes))
        y = jax.vmap(lambda s, l, e: sim(s, l, e))(self.speed, self.load, self.excitations)
        S, D, nb, C = self.shape
        y = y.reshape(S, D, nb, C, -1)
        X = jnp.fft.rfft(y, axis=-1)
        G = jnp.einsum("sdacf,sdbcf,f->sdcab", X, jnp.conj(X), self.weights).real
        P = jnp.einsum("sdact,stO->sdcaO", y.astype(jnp.complex128), self.projections)
        return G, P


@eqx.filter_jit
def basis_stats(basis: Basis, damping):
    """Jitted `Basis.stats`."""
    return basis.stats(damping)


@eqx.filter_jit
def basis_stats_vjp(basis: Basis, damping, cotangent):
    """Vector-Jacobian product of `Basis.stats` w.r.t. the damping values."""
    return jax.vjp(basis.stats, damping)[1](cotangent)[0]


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
    zero = tuple(e.scaled(0.0) for e in terms[0])
    per_basis = [zero, zero] + terms                               # b0, b1, error terms
    nb, S = len(per_basis), len(speeds)

    def stack(*leaves):                                            # (D, ...) x nb -> (S * D * nb, ...)
        a = jnp.stack(leaves, axis=1)
        return jnp.broadcast_to(a[None], (S,) + a.shape).reshape((S * draws * nb,) + a.shape[2:])

    exc = tuple(jax.tree_util.tree_map(stack, *[b[j] for b in per_basis]) for j in range(len(terms[0])))
    load = np.array([0.0, 1.0] + [0.0] * (nb - 2))
    return Basis(sim=sim, excitations=exc, speed=jnp.repeat(jnp.asarray(speeds, jnp.float64), draws * nb),
                 load=jnp.tile(jnp.asarray(load), S * draws),
                 weights=jnp.asarray(power_weights(sim.n_out, sim.fs_hz, band_hz)),
                 projections=jnp.asarray(order_projections(speeds, orders, sim.n_out, sim.fs_hz)),
                 shape=(S, draws, nb, len(sim.channel_names)), n_modes=len(sim.natural_frequencies_hz))
