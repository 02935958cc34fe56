"""The `faults` axis of a dataset spec: tooth faults as grid values, sizes fixed or random.

Each value of `faults` is "healthy", a fault spec string (`gearjax.mesh.faults.parse_fault`:
`"missing:wheel=gear,tooth=0"`), or a table with `type` and the fault's fields, where a
size may be a distribution (`gearjax.datasets.axes`) drawn per sample:

    faults = ["healthy", "missing:wheel=gear,tooth=0",
              {type = "spall", wheel = "gear", tooth = 0, start = 0.2, end = 0.8, band_mm = [0.0, 2.0],
               depth_um = {dist = "uniform", low = 20.0, high = 80.0}}]

A random size of value i is drawn from (seed, sample, "faults[i].<field>") only. Every
corner of the random sizes' box is validated against each preset's geometry
(`check_faults`) when the spec is built. The faulty GMS of a sample (over the fault period,
as `Simulator(faults=...)` assembles it: `faulty_gms_at`, 512 points per mesh period) is
built batched over the samples of a block, with the sizes traced (`with_sizes`).
"""
from __future__ import annotations

import dataclasses
import difflib
import itertools
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from .axes import parse_axis

__all__ = ["FaultEntry", "parse_faults", "fault_labels", "FAULT_LABELS", "HEALTHY", "gms_tables", "N_PHASE"]

HEALTHY = "healthy"
N_PHASE = 512                 # GMS points per mesh period (the Simulator's n_phase default)
#: fault fields that may be random (continuous sizes)
RANDOM_FIELDS = ("height_mm", "extent_mm", "tip_loss_mm", "start", "end", "depth_coef", "depth_um", "depth_mm",
                 "angle_deg", "depth_end_mm")
#: per-sample labels of the axis (besides the severity labels fault_<size>)
FAULT_LABELS = ("fault", "fault_type", "fault_wheel", "fault_tooth")


@dataclasses.dataclass(frozen=True)
class FaultEntry:
    """One value of the faults axis (validated by `parse_faults`): kind (a
    `FAULT_TYPES` key; None = healthy), fixed fields ((name, value), ...), random fields
    ((name, RandomAxis), ...); text: the spec string when given as one."""

    index: int
    kind: Optional[str] = None
    fixed: tuple = ()
    random: tuple = ()
    text: Optional[str] = None

    @property
    def healthy(self) -> bool:
        return self.kind is None

    def fault(self, values: Optional[dict] = None):
        """The fault config with the random fields at `values` (default: mid-range)."""
        from ..mesh.faults import FAULT_TYPES

        kw = dict(self.fixed)
        for k, ax in self.random:
            lo, hi = ax.bounds
            kw[k] = float(values[k]) if values is not None else 0.5 * (lo + hi)
        return FAULT_TYPES[self.kind](**kw)

    def corners(self) -> list:
        """The fault at every corner of the random fields' ranges (the nominal if none)."""
        if not self.random:
            return [self.fault()]
        names = [k for k, _ in self.random]
        return [self.fault(dict(zip(names, c))) for c in itertools.product(*(ax.bounds for _, ax in self.random))]

    def to_plain(self):
        if self.healthy:
            return HEALTHY
        if self.text is not None:
            return self.text
        d = {"type": self.kind}
        for k, v in self.fixed:
            d[k] = list(v) if isinstance(v, tuple) else v
        d.update({k: ax.to_dict() for k, ax in self.random})
        return d


def _prefixed(name: str, e: ValueError) -> ValueError:
    """name.field = ... from a config's 'field = ...' message (name: ... otherwise)."""
    msg = str(e)
    head = msg.split(" ", 1)[0]
    sep = "." if head.replace("_", "").replace("[", "").replace("]", "").isalnum() and " = " in msg[:60] else ": "
    return ValueError(f"{name}{sep}{msg}")


def _entry_from_string(i: int, v: str, method: str = "modal") -> FaultEntry:
    from ..mesh.faults import parse_fault

    if v.strip().lower() == HEALTHY:
        return FaultEntry(index=i, text=HEALTHY)
    try:
        f = parse_fault(v)
    except ValueError as e:
        raise ValueError(f"faults[{i}]: {e}") from None
    kind = v.strip().partition(":")[0].strip().lower()
    fixed = tuple((fl.name, getattr(f, fl.name)) for fl in dataclasses.fields(f) if getattr(f, fl.name) is not None)
    _refuse_bgu_contact(f"faults[{i}]", fixed, method)
    return FaultEntry(index=i, kind=kind, fixed=fixed, text=v.strip())


def _refuse_bgu_contact(name: str, fixed, method: str) -> None:
    """The group's through-face convention where the spec's method refuses it (`methods.SUPPORT`)."""
    if dict(fixed).get("contact") == "bgu":
        from ..dynamics.methods import refuse

        refuse(method, "through_face_bgu", f"{name}.contact = 'bgu'")


def _entry_from_table(i: int, v: dict, method: str = "modal") -> FaultEntry:
    from ..mesh.faults import FAULT_TYPES

    name = f"faults[{i}]"
    if "type" not in v:
        raise ValueError(f"{name}.type: required key is missing (one of: {', '.join(sorted(FAULT_TYPES))})")
    kind = v["type"]
    if not isinstance(kind, str) or kind.lower() not in FAULT_TYPES:
        raise ValueError(f"{name}.type = {kind!r} is not one of: {', '.join(sorted(FAULT_TYPES))}")
    kind = kind.lower()
    fields = tuple(f.name for f in dataclasses.fields(FAULT_TYPES[kind]))
    fixed, random = [], []
    for k, x in v.items():
        if k == "type":
            continue
        if k not in fields:
            near = difflib.get_close_matches(k, fields, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ValueError(f"{name}.{k}: unknown key for type = {kind!r}{hint}; valid: type, {', '.join(fields)}")
        if isinstance(x, dict):
            if k not in RANDOM_FIELDS:
                raise ValueError(f"{name}.{k} cannot be a distribution (random sizes: {', '.join(RANDOM_FIELDS)})")
            random.append((k, parse_axis(f"{name}.{k}", x, 0.0, None)))
        elif k == "band_mm":
            if not isinstance(x, (list, tuple)) or len(x) != 2:
                raise ValueError(f"{name}.band_mm = {x!r} must be [z0, z1] [mm]")
            fixed.append((k, tuple(x)))
        else:
            fixed.append((k, x))
    keys = {k for k, _ in fixed} | {k for k, _ in random}
    if kind == "through" and "band_mm" in keys:
        raise ValueError(f"{name}.band_mm: a through-face fault has no band_mm (use type = 'spall')")
    if kind in ("spall", "face") and "band_mm" not in keys:
        raise ValueError(f"{name}.band_mm: required key is missing for a spall ([z0, z1] mm; or type = 'through')")
    if kind in ("spall", "face", "through") and len(keys & {"depth_coef", "depth_um"}) != 1:
        raise ValueError(f"{name}.depth_um: give exactly one of depth_coef (0, 1] or depth_um [um]")
    _refuse_bgu_contact(name, fixed, method)
    order = lambda kv: fields.index(kv[0])  # noqa: E731  (field order: equal specs compare equal)
    return FaultEntry(index=i, kind=kind, fixed=tuple(sorted(fixed, key=order)), random=tuple(sorted(random, key=order)))


def parse_faults(value, presets, trains=None, method: str = "modal") -> tuple:
    """The faults axis: a tuple of `FaultEntry`, each corner checked against the first
    stage of every preset (or of every (label, train) of `trains`: the spec's geometries)
    (ValueError naming faults[i] and the field)."""
    from ..mesh.faults import check_faults
    from ..presets import get_train

    trains = [(f"preset {p}", get_train(p)) for p in presets] if trains is None else list(trains)

    if isinstance(value, tuple) and value and all(isinstance(e, FaultEntry) for e in value):
        value = [e.to_plain() for e in value]
    if not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f"faults must be a non-empty list of fault specs (\"healthy\", \"TYPE:key=value,...\" "
                         f"or tables), got {value!r}")
    out = []
    for i, v in enumerate(value):
        if isinstance(v, str):
            e = _entry_from_string(i, v, method)
        elif isinstance(v, dict):
            e = _entry_from_table(i, v, method)
        else:
            raise ValueError(f"faults[{i}] must be \"healthy\", a fault spec string or a table, got {v!r}")
        out.append(e)
    plain = [repr(e.to_plain()) for e in out]
    if len(set(plain)) != len(plain):
        raise ValueError(f"faults has duplicate values: {[e.to_plain() for e in out]}")
    for e in out:
        if e.healthy:
            continue
        name = f"faults[{e.index}]"
        try:
            corners = e.corners()
        except ValueError as err:
            raise _prefixed(name, err) from None
        for where, train in trains:
            geo = train.stages[0].geometry
            if geo.crowning_um > 0:
                raise ValueError(f"{name}: faults on a crowned stage are not supported ({where})")
            for f in corners:
                try:
                    check_faults(geo, [f])
                except ValueError as err:
                    raise ValueError(f"{_prefixed(name, err)} ({where})") from None
    return tuple(out)


def severity_names(entries) -> tuple:
    """Label names fault_<size> of every size any entry has (in order of appearance)."""
    names = []
    for e in entries:
        if not e.healthy:
            for k in e.fault().severity():
                if f"fault_{k}" not in names:
                    names.append(f"fault_{k}")
    return tuple(names)


def random_values(entry: FaultEntry, seed: int, g) -> dict:
    """{field: (n,) float64} of the random sizes of the samples g."""
    return {k: ax.sample(seed, g) for k, ax in entry.random}


def fault_labels(entries, which, seed: int, g) -> dict:
    """Labels of samples g whose faults-axis index is `which` (arrays (n,)): fault (index),
    fault_type ("healthy" or `fault_label`'s type), fault_wheel ("" if healthy),
    fault_tooth (NaN if healthy), fault_<size> (NaN where the fault has no such size).
    Vectorised: a random size is its drawn value (every draw lies in the box whose corners
    `parse_faults` validated), the others those of `fault_label` of the entry."""
    from ..mesh.faults import fault_label

    g = np.asarray(g, np.int64)
    which = np.asarray(which, np.int64)
    n = len(g)
    out = {"fault": which.copy(), "fault_type": np.full(n, HEALTHY, dtype=object),
           "fault_wheel": np.full(n, "", dtype=object), "fault_tooth": np.full(n, np.nan)}
    for s in severity_names(entries):
        out[s] = np.full(n, np.nan)
    for e in entries:
        rows = np.flatnonzero(which == e.index)
        if e.healthy or rows.size == 0:
            continue
        vals = random_values(e, seed, g[rows])
        nom = fault_label(e.fault())          # a draw's type, wheel, tooth are the entry's
        out["fault_type"][rows], out["fault_wheel"][rows], out["fault_tooth"][rows] = nom["type"], nom["wheel"], nom["tooth"]
        for k, v in nom.items():
            if k in ("type", "wheel", "tooth"):
                continue
            if k in vals:
                v = vals[k]
            elif k == "depth_end_mm" and "depth_end_mm" not in dict(e.fixed) and "depth_mm" in vals:
                v = vals["depth_mm"]          # a crack of constant depth (RootCrack.severity)
            out[f"fault_{k}"][rows] = v
    return out


# ---------------------------------------------------------------------- batched GMS
_FNS: dict = {}


def _tables_fn(geometry, options, entry: FaultEntry):
    """jit(vmap) of (random sizes (B,) each) -> (GMS (B, P n), fault force (B, P n)), and P."""
    from ..mesh.faults import check_faults, fault_period, faulty_gms_at, healthy_cells, with_sizes

    key = (geometry, options, entry)
    if key not in _FNS:
        nominal = check_faults(geometry, [entry.fault()])[0]
        P = fault_period(geometry, [nominal])
        tau = jnp.arange(P * N_PHASE, dtype=jnp.float64) / N_PHASE
        names = tuple(k for k, _ in entry.random)
        cells = healthy_cells(geometry, options, N_PHASE, P)      # as `faulty_gms`

        def one(*vals):
            f = with_sizes(nominal, **dict(zip(names, vals))) if names else nominal
            g, h, force = faulty_gms_at(geometry, (f,), tau, options, validate=False)
            return (g if cells is None else g - h + cells), force

        fn = jax.jit(jax.vmap(one)) if names else jax.jit(lambda: tuple(v[None] for v in one()))
        _FNS[key] = (fn, P, names)
    return _FNS[key]


def gms_tables(stage, entry: FaultEntry, values: Optional[dict] = None, n: int = 1) -> tuple:
    """(GMS (n, P N_PHASE) [N/m], displacement force (n, P N_PHASE) [N], P) of the
    entry's fault on `stage` (a train stage) at the random sizes `values` ({field: (n,)});
    without random sizes, one evaluation broadcast to n rows."""
    fn, P, names = _tables_fn(stage.geometry, stage.gms, entry)
    if names:
        g, f = fn(*[jnp.asarray(np.asarray(values[k], np.float64)) for k in names])
        return np.asarray(g), np.asarray(f), P
    g, f = fn()
    return np.repeat(np.asarray(g), n, 0), np.repeat(np.asarray(f), n, 0), P
