"""The one set of input validators. Every message has one form:

    "name = value is outside its valid range [a, b] unit"

(or "name must be ..." for a wrong type or choice). Python, NumPy and 0-d JAX scalars
are accepted as numbers (booleans are not). Validation happens in constructors and
host-side entry points, before any computation, never inside `jit`.
"""
from __future__ import annotations

import math
import numbers
from typing import Iterable, Optional

import numpy as np

__all__ = ["number", "integer", "choice", "flag", "number_list", "fmt", "range_text"]


def fmt(v) -> str:
    """A value as the user would write it (no `np.float64(...)` wrappers)."""
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (numbers.Integral, np.integer)):
        return str(int(v))
    if isinstance(v, (numbers.Real, np.floating)):
        f = float(v)
        return repr(f) if math.isfinite(f) else str(f)
    return repr(v)


def range_text(lo, hi, lo_open: bool = False, hi_open: bool = False) -> str:
    lo_s = "-inf" if lo is None else fmt(lo)
    hi_s = "inf" if hi is None else fmt(hi)
    lb = "(" if (lo_open or lo is None) else "["
    rb = ")" if (hi_open or hi is None) else "]"
    return f"{lb}{lo_s}, {hi_s}{rb}"


def _scalar(name: str, v):
    """v as a Python float/int if it is a real scalar (Python, NumPy, 0-d JAX), else raise."""
    if isinstance(v, (bool, np.bool_)):
        raise ValueError(f"{name} must be a number, got {v!r}")
    if isinstance(v, (numbers.Integral, np.integer)):
        return int(v)
    if isinstance(v, (numbers.Real, np.floating)):
        return float(v)
    shape = getattr(v, "shape", None)
    if shape == () and hasattr(v, "dtype"):
        kind = np.dtype(v.dtype).kind
        try:
            if kind in "iu":
                return int(v)
            if kind == "f":
                return float(v)
        except Exception:   # a tracer: not a concrete number
            pass
    raise ValueError(f"{name} must be a number, got {v!r}")


def number(name: str, v, lo=None, hi=None, *, lo_open: bool = False, hi_open: bool = False,
           unit: str = "", optional: bool = False, note: str = ""):
    """A finite real number within [lo, hi] (open ends as asked); returns a Python float."""
    if v is None and optional:
        return None
    f = float(_scalar(name, v))
    bad = (not math.isfinite(f) or (lo is not None and (f <= lo if lo_open else f < lo))
           or (hi is not None and (f >= hi if hi_open else f > hi)))
    if bad:
        u = f" {unit}" if unit else ""
        n = f" ({note})" if note else ""
        raise ValueError(f"{name} = {fmt(v)} is outside its valid range "
                         f"{range_text(lo, hi, lo_open, hi_open)}{u}{n}")
    return f


def integer(name: str, v, lo=None, hi=None, *, unit: str = "", optional: bool = False, note: str = ""):
    """An integer within [lo, hi] (integral floats such as 3.0 are accepted); returns int."""
    if v is None and optional:
        return None
    s = _scalar(name, v)
    if isinstance(s, float) and not (math.isfinite(s) and s == int(s)):
        raise ValueError(f"{name} must be an integer, got {fmt(v)}")
    i = int(s)
    if (lo is not None and i < lo) or (hi is not None and i > hi):
        u = f" {unit}" if unit else ""
        n = f" ({note})" if note else ""
        raise ValueError(f"{name} = {i} is outside its valid range {range_text(lo, hi)}{u}{n}")
    return i


def choice(name: str, v, options: Iterable[str]):
    """One of the given strings."""
    opts = tuple(options)
    if not isinstance(v, str) or v not in opts:
        raise ValueError(f"{name} = {v!r} is not one of: {', '.join(opts)}")
    return v


def flag(name: str, v) -> bool:
    if not isinstance(v, (bool, np.bool_)):
        raise ValueError(f"{name} must be true or false, got {v!r}")
    return bool(v)


def number_list(name: str, v, lo=None, hi=None, *, lo_open: bool = False, unit: str = "",
                min_len: int = 1, integer_values: bool = False, unique: bool = True) -> tuple:
    """A non-empty list/tuple (or 1-D array) of numbers, each checked like `number`."""
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if not isinstance(v, (list, tuple)):
        raise ValueError(f"{name} must be a list, got {v!r}")
    if len(v) < min_len:
        raise ValueError(f"{name} has {len(v)} values; at least {min_len} needed")
    chk = integer if integer_values else number
    kw = {} if integer_values else {"lo_open": lo_open}
    out = tuple(chk(f"{name}[{i}]", x, lo, hi, unit=unit, **kw) for i, x in enumerate(v))
    if unique and len(set(out)) != len(out):
        raise ValueError(f"{name} has duplicate values: {list(out)}")
    return out


def optional_positive(name: str, v, unit: str = "") -> Optional[float]:
    return number(name, v, 0.0, None, lo_open=True, unit=unit, optional=True)
