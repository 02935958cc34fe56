"""Random axes of a dataset spec: a parameter drawn per sample from a distribution.

Besides a grid (a list of values), a spec parameter may be a table naming a
distribution (TOML inline table):

    speeds_rps = {dist = "uniform", low = 10.0, high = 40.0}
    loads_nm   = {dist = "normal", mean = 10.0, sd = 2.0, low = 0.0, high = 20.0}
    speeds_rps = {dist = "log-uniform", low = 5.0, high = 50.0}
    loads_nm   = {dist = "choice", values = [5.0, 10.0, 20.0], weights = [1, 2, 1]}
    grades     = {dist = "integer", low = 3, high = 8}


Distributions: uniform on [low, high]; log-uniform (log x uniform on [log low, log high],
0 < low); normal with mean and sd truncated to [low, high] (bounds required, so a value
stays in the parameter's valid range); choice among values with optional weights
(normalised); integer: uniform on the integers low, low + 1, ..., high (integer-valued
parameters only, e.g. grades; those take choice or integer). Unknown keys are errors
naming the key.

Reproducibility: the value of sample g (global sample index) is drawn from the key
fold_in(fold_in(key(seed), g), stream(name)), stream(name) = CRC-32 of the axis name
OR 2^31 (never a train-stage index 0, 1, ... nor the noise/pitch streams), so it depends on
(seed, g, name) only: not on chunking, batch width or the other axes.
"""
from __future__ import annotations

import dataclasses
import math
import zlib
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from .. import _checks
from ..random import check_seed

__all__ = ["RandomAxis", "DISTRIBUTIONS", "parse_axis", "axis_stream"]

DISTRIBUTIONS = ("uniform", "log-uniform", "normal", "choice", "integer")
INTEGER_DISTRIBUTIONS = ("choice", "integer")
_KEYS = {"integer": ("dist", "low", "high"), "uniform": ("dist", "low", "high"), "log-uniform": ("dist", "low", "high"),
         "normal": ("dist", "mean", "sd", "low", "high"), "choice": ("dist", "values", "weights")}
_REQUIRED = {"integer": ("low", "high"), "uniform": ("low", "high"), "log-uniform": ("low", "high"), "normal": ("mean", "sd", "low", "high"),
             "choice": ("values",)}


def axis_stream(name: str) -> int:
    """The fold-in tag of an axis: CRC-32 of its name with bit 31 set."""
    return (zlib.crc32(name.encode()) & 0x7FFFFFFF) | 0x80000000


@dataclasses.dataclass(frozen=True)
class RandomAxis:
    """A distribution of one spec parameter (validated by `parse_axis`; plain values)."""

    name: str
    dist: str
    low: Optional[float] = None
    high: Optional[float] = None
    mean: Optional[float] = None
    sd: Optional[float] = None
    values: tuple = ()
    weights: tuple = ()

    @property
    def bounds(self) -> tuple[float, float]:
        """(smallest, largest) value a draw can take."""
        if self.dist == "choice":
            return min(self.values), max(self.values)
        return self.low, self.high

    def __iter__(self):
        """Iterating an axis gives its bounds, so max() / min() of a spec parameter are its
        range whether it is a grid or an axis."""
        return iter(self.bounds)

    def sample(self, seed: int, indices) -> np.ndarray:
        """float64 values of the samples with global indices `indices`."""
        check_seed(seed)
        g = np.asarray(indices, dtype=np.int64).reshape(-1)
        if g.size == 0:
            return np.zeros(0)
        if g.min() < 0 or g.max() >= 2**32:
            raise ValueError("indices must lie in [0, 2^32)")
        out = _sample_jit(self, jax.random.key(seed), jnp.asarray(g.astype(np.uint32)))
        return np.asarray(out, np.float64)

    def to_dict(self) -> dict:
        keys = _KEYS[self.dist]
        d = {}
        for k in keys:
            v = getattr(self, k)
            if k == "weights" and not v:
                continue
            d[k] = list(v) if isinstance(v, tuple) else v
        return d


def _one(axis: RandomAxis, key):
    if axis.dist == "integer":
        return jax.random.randint(key, (), int(axis.low), int(axis.high) + 1).astype(jnp.float64)
    if axis.dist == "uniform":
        return jax.random.uniform(key, (), jnp.float64, axis.low, axis.high)
    if axis.dist == "log-uniform":
        return jnp.exp(jax.random.uniform(key, (), jnp.float64, math.log(axis.low), math.log(axis.high)))
    if axis.dist == "normal":
        a, b = (axis.low - axis.mean) / axis.sd, (axis.high - axis.mean) / axis.sd
        z = jax.random.truncated_normal(key, a, b, (), jnp.float64)
        return jnp.clip(axis.mean + axis.sd * z, axis.low, axis.high)
    vals = jnp.asarray(axis.values, jnp.float64)
    p = jnp.asarray(axis.weights, jnp.float64) if axis.weights else jnp.full(len(axis.values), 1.0 / len(axis.values))
    return vals[jax.random.choice(key, len(axis.values), (), p=p)]


def _sample(axis: RandomAxis, root, g):
    tag = axis_stream(axis.name)
    return jax.vmap(lambda i: _one(axis, jax.random.fold_in(jax.random.fold_in(root, i), tag)))(g)


_sample_jit = jax.jit(_sample, static_argnums=0)


def parse_axis(name: str, value, lo=None, hi=None, *, lo_open: bool = False, unit: str = "",
               integer: bool = False) -> RandomAxis:
    """A `RandomAxis` from a spec table (dict), its values checked against the parameter's
    valid range [lo, hi] (ValueError naming `name.key`); integer: an integer-valued
    parameter (dist choice of integers, or integer)."""
    if not isinstance(value, dict):
        raise ValueError(f"{name} must be a list of values or a distribution table, got {value!r}")
    if "dist" not in value:
        raise ValueError(f"{name}.dist: required key is missing (one of: {', '.join(DISTRIBUTIONS)})")
    dist = _checks.choice(f"{name}.dist", value["dist"], INTEGER_DISTRIBUTIONS if integer else DISTRIBUTIONS)
    for k in value:
        if k not in _KEYS[dist]:
            raise ValueError(f"{name}.{k}: unknown key for dist = {dist!r}; valid: {', '.join(_KEYS[dist])}")
    for k in _REQUIRED[dist]:
        if k not in value:
            raise ValueError(f"{name}.{k}: required key is missing for dist = {dist!r}")

    def num(k, lo_=lo, lo_open_=lo_open):
        return _checks.number(f"{name}.{k}", value[k], lo_, hi, lo_open=lo_open_, unit=unit)

    if dist == "integer":
        low = _checks.integer(f"{name}.low", value["low"], lo, hi, unit=unit)
        high = _checks.integer(f"{name}.high", value["high"], low, hi, unit=unit, note=f"at least {name}.low")
        return RandomAxis(name=name, dist=dist, low=low, high=high)
    if dist == "choice":
        vals = _checks.number_list(f"{name}.values", value["values"], lo, hi, lo_open=lo_open, unit=unit,
                                   integer_values=integer)
        w = ()
        if "weights" in value:
            w = _checks.number_list(f"{name}.weights", value["weights"], 0.0, None, unique=False)
            if len(w) != len(vals):
                raise ValueError(f"{name}.weights has {len(w)} values; {name}.values has {len(vals)}")
            if sum(w) <= 0:
                raise ValueError(f"{name}.weights must have a positive sum")
            w = tuple(x / sum(w) for x in w)
        return RandomAxis(name=name, dist=dist, values=vals, weights=w)
    low = num("low", lo if dist != "log-uniform" else max(lo or 0.0, 0.0), lo_open or dist == "log-uniform")
    high = num("high")
    if not high > low:
        raise ValueError(f"{name}.high = {_checks.fmt(value['high'])} is outside its valid range "
                         f"({_checks.fmt(low)}, {_checks.fmt(hi) if hi is not None else 'inf'}] {unit}".rstrip()
                         + f" (above {name}.low)")
    if dist == "normal":
        mean = _checks.number(f"{name}.mean", value["mean"], low, high, unit=unit)
        sd = _checks.number(f"{name}.sd", value["sd"], 0.0, None, lo_open=True, unit=unit)
        return RandomAxis(name=name, dist=dist, low=low, high=high, mean=mean, sd=sd)
    return RandomAxis(name=name, dist=dist, low=low, high=high)
