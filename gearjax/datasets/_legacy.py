"""Batched, reproducible, crash-safe generation of simulated vibration datasets.

A `DatasetSpec` (TOML, validated) defines a grid of samples

    product(presets, grades, speeds_rps, loads_nm) x draws

with a *global sample index* g (draw varies fastest, then load, speed, grade, preset),
so the samples of one (preset, grade) group are contiguous. Draw g uses the PRNG key
fold_in(key(seed), g): its profile errors depend only on the spec and g, never on
chunking, order or worker count.

Samples are stored in a zarr (v3) store written through xarray: `signals` (sample,
channel, time) float32 (computed in float64), per-sample labels, `valid`, and the spec
in the attributes. The store is split into chunks of `chunk_size` samples along
`sample`; one chunk is one task (in-process or a dask task), written by region, then
recorded by an atomic marker file `STORE/.gearjax/done/<chunk>.json`. The attribute
`gearjax_status` becomes "complete" only once every chunk is recorded.

Bit-reproducibility: on XLA:CPU the float64 result of a vmapped draw depends (at the
1e-9 relative level) on the compiled batch width, not on the lane or the other lanes.
Every block of draws is therefore simulated by `Simulator.run_batch` at the fixed width
`vmap_width` (a spec value, default 8), padded with copies of the last draw, so the
result is bit-identical for any chunk size, order or number of workers.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import time
import uuid
from pathlib import Path
from typing import Callable, Iterator, Optional, Sequence

import numpy as np

import gearjax
from .._resources import available_memory_bytes

__all__ = ["DatasetSpec", "generate", "open", "iter_batches", "auto_chunk_size", "store_info",
           "simulate_samples", "load_spec"]

_builtin_open = open
_QUIET_WARNINGS = ("Object at .gearjax is not recognized", "Consolidated metadata is currently not part")


class _quiet:
    """Silence zarr's notes about the .gearjax metadata folder and consolidated metadata."""

    def __enter__(self):
        import warnings

        self._cm = warnings.catch_warnings()
        self._cm.__enter__()
        for m in _QUIET_WARNINGS:
            warnings.filterwarnings("ignore", message=m)

    def __exit__(self, *a):
        return self._cm.__exit__(*a)

_TOP_KEYS = ("presets", "speeds_rps", "loads_nm", "grades", "draws", "duration_s", "settle_s",
             "fs_hz", "channels", "seed", "source")
_ADV_KEYS = ("vmap_width", "force_invalid_samples", "max_abs")
META_DIR = ".gearjax"
STATUS_ATTR = "gearjax_status"


# ====================================================================== spec
def _num(key, v, lo=None, lo_open=False, integer=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
        kind = "an integer" if integer else "a number"
        raise ValueError(f"{key} must be {kind}, got {v!r}")
    if not math.isfinite(v):
        raise ValueError(f"{key} = {v!r} must be finite")
    if lo is not None and (v <= lo if lo_open else v < lo):
        rng = f"({lo}, inf)" if lo_open else f"[{lo}, inf)"
        raise ValueError(f"{key} = {v!r} is outside its valid range {rng}")
    return v


def _list(key, v, kind):
    if not isinstance(v, (list, tuple)):
        raise ValueError(f"{key} must be a list, got {v!r}")
    if len(v) == 0:
        raise ValueError(f"{key} is empty (the sample grid would be empty)")
    if kind is str and not all(isinstance(x, str) for x in v):
        raise ValueError(f"{key} must be a list of strings, got {v!r}")
    if len(set(v)) != len(v):
        raise ValueError(f"{key} has duplicate values: {v!r}")
    return tuple(v)


@dataclasses.dataclass(frozen=True)
class DatasetSpec:
    """A dataset definition (validated at construction; plain values only).

    presets: train presets (see `gearjax.trains.TRAIN_PRESETS`); speeds_rps: input
    speeds [rev/s]; loads_nm: output torques [N m]; grades: quality grades of `source`
    (0 of "bgu" = ideal gears); draws: random draws per combination (>= 1);
    duration_s: kept signal [s]; settle_s: discarded transient [s] (None: Simulator
    default); fs_hz: sampling rate [Hz] (>= 6 x mesh frequency); channels: output
    channels (accelerations in g); seed: root PRNG seed.
    Advanced: vmap_width: compiled batch width (fixes the float rounding, see module
    doc); force_invalid_samples: global indices whose output is replaced by NaN (for
    testing the invalid-draw path); max_abs: largest plausible |signal| (channel units);
    larger values flag the draw invalid.
    """

    presets: tuple
    speeds_rps: tuple
    loads_nm: tuple
    grades: tuple
    draws: int
    duration_s: float
    fs_hz: float
    settle_s: Optional[float] = None
    channels: tuple = ("vertical", "horizontal")
    seed: int = 0
    source: str = "bgu"
    vmap_width: int = 8
    force_invalid_samples: tuple = ()
    max_abs: float = 1e6

    def __post_init__(self):
        from ..mesh.deviations import ProfileErrorSpec
        from ..dynamics.simulate import Simulator
        from ..presets import TRAIN_PRESETS, get_train

        s = object.__setattr__
        s(self, "presets", _list("presets", self.presets, str))
        for p in self.presets:
            if p not in TRAIN_PRESETS:
                raise ValueError(f"presets: {p!r} is unknown; valid presets: {', '.join(TRAIN_PRESETS)}")
        s(self, "speeds_rps", tuple(float(_num(f"speeds_rps[{i}]", v, 0, lo_open=True))
                                    for i, v in enumerate(_list("speeds_rps", self.speeds_rps, float))))
        s(self, "loads_nm", tuple(float(_num(f"loads_nm[{i}]", v, 0))
                                  for i, v in enumerate(_list("loads_nm", self.loads_nm, float))))
        if not isinstance(self.source, str):
            raise ValueError(f"source must be a string, got {self.source!r}")
        grades = _list("grades", self.grades, int)
        for i, g in enumerate(grades):
            _num(f"grades[{i}]", g, integer=True)
            try:
                ProfileErrorSpec(grade=g, source=self.source)
            except ValueError as e:
                raise ValueError(f"grades[{i}]: {e}") from None
        s(self, "grades", tuple(int(g) for g in grades))
        _num("draws", self.draws, 1, integer=True)
        s(self, "duration_s", float(_num("duration_s", self.duration_s, 0, lo_open=True)))
        s(self, "fs_hz", float(_num("fs_hz", self.fs_hz, 0, lo_open=True)))
        if int(round(self.duration_s * self.fs_hz)) < 2:
            raise ValueError(f"duration_s = {self.duration_s} gives fewer than 2 samples at fs_hz = {self.fs_hz}")
        if self.settle_s is not None:
            s(self, "settle_s", float(_num("settle_s", self.settle_s, 0)))
        s(self, "channels", _list("channels", self.channels, str))
        _num("seed", self.seed, 0, integer=True)
        if self.seed >= 2**63:
            raise ValueError(f"seed = {self.seed} is outside its valid range [0, 2^63)")
        _num("vmap_width", self.vmap_width, 1, integer=True)
        if self.vmap_width > 4096:
            raise ValueError(f"vmap_width = {self.vmap_width} is outside its valid range [1, 4096]")
        fi = self.force_invalid_samples
        if not isinstance(fi, (list, tuple)):
            raise ValueError(f"force_invalid_samples must be a list of sample indices, got {fi!r}")
        for i, g in enumerate(fi):
            _num(f"force_invalid_samples[{i}]", g, 0, integer=True)
            if g >= self.n_samples:
                raise ValueError(f"force_invalid_samples[{i}] = {g} is outside its valid range "
                                 f"[0, {self.n_samples - 1}]")
        s(self, "force_invalid_samples", tuple(sorted(set(int(g) for g in fi))))
        s(self, "max_abs", float(_num("max_abs", self.max_abs, 0, lo_open=True)))
        # physics checks (cheap: no Simulator is built)
        for p in self.presets:
            train = get_train(p)
            probe = _Probe(train, self.fs_hz)
            try:
                Simulator._channel_matrix(probe, list(self.channels))
            except ValueError as e:
                raise ValueError(f"channels (preset {p}): {str(e).split(';')[0]}") from None
            for v in self.speeds_rps:
                for ld in self.loads_nm:
                    try:
                        Simulator.check_operating_point(probe, v, ld)
                    except ValueError as e:
                        raise ValueError(f"preset {p}, speed {v:g} rps: {e}") from None

    # ------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, d: dict) -> "DatasetSpec":
        """From the parsed TOML (top-level keys, optional [advanced] table)."""
        if not isinstance(d, dict):
            raise ValueError("spec must be a table")
        kw = {}
        for k, v in d.items():
            if k == "advanced":
                if not isinstance(v, dict):
                    raise ValueError(f"advanced must be a table, got {v!r}")
                for ak, av in v.items():
                    if ak not in _ADV_KEYS:
                        raise ValueError(f"advanced.{ak}: unknown key; valid: {', '.join(_ADV_KEYS)}")
                    kw[ak] = av
            elif k in _TOP_KEYS:
                kw[k] = v
            else:
                raise ValueError(f"{k}: unknown key; valid: {', '.join(_TOP_KEYS)}, [advanced]")
        for k in ("presets", "speeds_rps", "loads_nm", "grades", "draws", "duration_s", "fs_hz"):
            if k not in kw:
                raise ValueError(f"{k}: required key is missing")
        return cls(**kw)

    @classmethod
    def from_toml(cls, text: str) -> "DatasetSpec":
        import tomllib

        try:
            d = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"spec: malformed TOML: {e}") from None
        return cls.from_dict(d)

    def to_dict(self) -> dict:
        """Plain dict in the TOML layout (settle_s omitted when None)."""
        d = {k: (list(getattr(self, k)) if isinstance(getattr(self, k), tuple) else getattr(self, k))
             for k in _TOP_KEYS}
        if d["settle_s"] is None:
            del d["settle_s"]
        d["advanced"] = {k: (list(getattr(self, k)) if isinstance(getattr(self, k), tuple) else getattr(self, k))
                         for k in _ADV_KEYS}
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def to_toml(self) -> str:
        def val(v):
            if isinstance(v, list):
                return "[" + ", ".join(val(x) for x in v) + "]"
            if isinstance(v, str):
                return json.dumps(v)
            return repr(v)

        d = self.to_dict()
        adv = d.pop("advanced")
        lines = [f"{k} = {val(v)}" for k, v in d.items()] + ["", "[advanced]"]
        lines += [f"{k} = {val(v)}" for k, v in adv.items()]
        return "\n".join(lines) + "\n"

    # ------------------------------------------------------------ grid
    @property
    def group_size(self) -> int:
        """Samples per (preset, grade) group."""
        return len(self.speeds_rps) * len(self.loads_nm) * self.draws

    @property
    def n_samples(self) -> int:
        return len(self.presets) * len(self.grades) * self.group_size

    @property
    def n_time(self) -> int:
        return int(round(self.duration_s * self.fs_hz))

    def labels(self) -> dict:
        """Per-sample labels (numpy arrays of length n_samples), in global-index order."""
        nP, nG, nS, nL, D = (len(self.presets), len(self.grades), len(self.speeds_rps),
                             len(self.loads_nm), self.draws)
        p, gr, s, ld, d = np.unravel_index(np.arange(self.n_samples), (nP, nG, nS, nL, D))
        return {"sample": np.arange(self.n_samples, dtype=np.int64),
                "preset": np.asarray(self.presets, dtype=object)[p],
                "grade": np.asarray(self.grades, dtype=np.int64)[gr],
                "speed_rps": np.asarray(self.speeds_rps)[s],
                "load_nm": np.asarray(self.loads_nm)[ld],
                "draw": d.astype(np.int64)}


class _Probe:
    """Stand-in carrying what Simulator's validators read (train, fs)."""

    def __init__(self, train, fs):
        self.train, self.fs = train, fs


def load_spec(path) -> DatasetSpec:
    """Read and validate a spec TOML file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"--spec {path}: file does not exist")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"--spec {path}: cannot read ({e})") from None
    return DatasetSpec.from_toml(text)


# ====================================================================== simulation
_SIMS: dict = {}


def _simulator(spec: DatasetSpec, preset: str):
    """Simulator for (preset, fs, duration, settle, channels), cached per process."""
    from ..dynamics.simulate import Simulator
    from ..presets import get_train

    key = (preset, spec.fs_hz, spec.duration_s, spec.settle_s, spec.channels)
    if key not in _SIMS:
        _SIMS[key] = Simulator(get_train(preset), fs_hz=spec.fs_hz, duration_s=spec.duration_s,
                               settle_s=spec.settle_s, channels=spec.channels)
    return _SIMS[key]


def _shard(tree, width):
    """Shard the leading (batch) axis over the local devices when there are several."""
    import jax

    devs = jax.devices()
    if len(devs) < 2 or width % len(devs):
        return tree
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    sh = NamedSharding(Mesh(np.asarray(devs), ("batch",)), PartitionSpec("batch"))
    return jax.tree_util.tree_map(lambda v: jax.device_put(v, sh), tree)


def simulate_samples(spec: DatasetSpec, indices: Sequence[int]) -> tuple:
    """Simulate global samples `indices` (all of one (preset, grade) group) in float64.

    Returns (signals (n, n_channels, T) float64 with NaN for invalid draws, valid (n,)
    bool). Blocks of `spec.vmap_width` draws are run by `Simulator.run_batch`.
    """
    import jax
    import jax.numpy as jnp

    from ..mesh.deviations import ProfileErrorSpec

    idx = np.asarray(indices, dtype=np.int64)
    lab = spec.labels()
    grp = idx // spec.group_size
    if len(idx) == 0 or np.any(grp != grp[0]):
        raise ValueError("indices must be non-empty and in one (preset, grade) group")
    preset, grade = lab["preset"][idx[0]], int(lab["grade"][idx[0]])
    sim = _simulator(spec, preset)
    pspec = ProfileErrorSpec(grade=grade, source=spec.source)
    W = spec.vmap_width
    root = jax.random.key(spec.seed)
    out = np.empty((len(idx), len(spec.channels), spec.n_time))
    for a in range(0, len(idx), W):
        blk = idx[a:a + W]
        pad = np.concatenate([blk, np.repeat(blk[-1:], W - len(blk))])
        keys = jax.vmap(lambda i: jax.random.fold_in(root, i))(jnp.asarray(pad))
        exc = sim.draw_excitations(keys, pspec)
        sp, ld = jnp.asarray(lab["speed_rps"][pad]), jnp.asarray(lab["load_nm"][pad])
        sp, ld, exc = _shard((sp, ld, exc), W)
        y = np.asarray(sim.run_batch(sp, ld, exc))
        out[a:a + len(blk)] = y[:len(blk)]
    forced = np.isin(idx, spec.force_invalid_samples)
    out[forced] = np.nan
    with np.errstate(invalid="ignore"):
        valid = np.all(np.isfinite(out), axis=(1, 2)) & (np.max(np.abs(np.nan_to_num(out, nan=np.inf)),
                                                                axis=(1, 2)) <= spec.max_abs)
    out[~valid] = np.nan
    return out, valid


# ====================================================================== store layout
def auto_chunk_size(spec: DatasetSpec, workers: int = 1, memory_bytes: Optional[int] = None) -> int:
    """Samples per chunk: a multiple of vmap_width with a ~16 MB float32 zarr chunk, a
    float64 chunk buffer below 1/16 of the available memory per worker, and at least
    two chunks per worker when the dataset allows it."""
    W = spec.vmap_width
    per = len(spec.channels) * spec.n_time
    mem = available_memory_bytes() if memory_bytes is None else memory_bytes
    c = min((16 << 20) // (4 * per), mem // (16 * max(1, workers) * 8 * per))
    c = min(c, math.ceil(spec.n_samples / (2 * max(1, workers))))
    return int(max(W, (c // W) * W))


def _chunks(n: int, c: int):
    return [(a, min(n, a + c)) for a in range(0, n, c)]


def _segments(spec: DatasetSpec, a: int, b: int):
    """Split [a, b) at (preset, grade) group boundaries."""
    G = spec.group_size
    out, s = [], a
    while s < b:
        e = min(b, (s // G + 1) * G)
        out.append((s, e))
        s = e
    return out


def _write_json_atomic(path: Path, obj) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    with _builtin_open(tmp, "w") as f:
        json.dump(obj, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _done_dir(store: Path) -> Path:
    return Path(store) / META_DIR / "done"


def _run_chunk(store: str, spec_json: str, k: int, a: int, b: int) -> dict:
    """Task: simulate chunk k = samples [a, b), write its region, then its done marker."""
    import xarray as xr

    t0 = time.perf_counter()
    spec = DatasetSpec.from_dict(json.loads(spec_json))
    sig, val = [], []
    for s, e in _segments(spec, a, b):
        y, v = simulate_samples(spec, range(s, e))
        sig.append(y)
        val.append(v)
    y = np.concatenate(sig).astype(np.float32)
    v = np.concatenate(val)
    ds = xr.Dataset({"signals": (("sample", "channel", "time"), y), "valid": (("sample",), v)})
    with _quiet():
        ds.to_zarr(store, region={"sample": slice(a, b)}, mode="r+", consolidated=False)
    inv = [int(a + i) for i in np.flatnonzero(~v)]
    rec = {"chunk": k, "start": a, "stop": b, "invalid": inv, "seconds": time.perf_counter() - t0,
           "pid": os.getpid()}
    _write_json_atomic(_done_dir(Path(store)) / f"{k:06d}.json", rec)
    return rec


# ====================================================================== store creation / checks
def store_info(path) -> Optional[dict]:
    """The gearjax metadata of an existing store (None if `path` is not a gearjax store)."""
    m = Path(path) / META_DIR / "store.json"
    if not m.is_file():
        return None
    try:
        return json.loads(m.read_text())
    except (OSError, ValueError):
        return None


def _probe_writable(parent: Path, flag: str) -> None:
    if not parent.exists():
        raise ValueError(f"{flag} {parent}: directory does not exist")
    if not parent.is_dir():
        raise ValueError(f"{flag} {parent}: not a directory")
    probe = parent / f".gearjax-probe-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    try:
        probe.mkdir()
        probe.rmdir()
    except OSError as e:
        raise ValueError(f"{flag} {parent}: directory is not writable ({e.strerror})") from None


def _create_store(spec: DatasetSpec, out: Path, chunk: int) -> None:
    """Create the full-size store (labels written, signals pending) under a temporary
    name, then rename it into place (atomic: no half-created store at `out`)."""
    import dask.array as da
    import xarray as xr

    n, nch, T = spec.n_samples, len(spec.channels), spec.n_time
    lab = spec.labels()
    settle = "simulator default (per preset)" if spec.settle_s is None else \
        math.ceil(spec.settle_s * spec.fs_hz - 1e-9) / spec.fs_hz
    attrs = {STATUS_ATTR: "incomplete", "gearjax_version": gearjax.__version__,
             "spec_json": spec.to_json(), "spec_toml": spec.to_toml(), "chunk_size": chunk,
             "fs_hz": spec.fs_hz, "settle_s": settle, "sample_order": "preset, grade, speed_rps, load_nm, draw",
             "key_rule": "draw key = jax.random.fold_in(jax.random.key(seed), sample)",
             "description": "gearjax simulated gear vibration (Cohen et al., Nonlinear Dynamics 2024)"}
    ds = xr.Dataset(
        {"signals": (("sample", "channel", "time"),
                     da.full((n, nch, T), np.nan, dtype=np.float32, chunks=(chunk, nch, T)),
                     {"units": "g", "long_name": "acceleration (float64 simulation stored as float32); "
                                                 "NaN where valid is False"}),
         "valid": (("sample",), da.zeros((n,), dtype=bool, chunks=(chunk,)),
                   {"long_name": "finite, plausible draw (False: diverged / NaN / |x| > max_abs, or not written)"})},
        coords={"sample": ("sample", lab["sample"], {"long_name": "global sample index"}),
                "channel": ("channel", np.asarray(spec.channels, dtype=object)),
                "time": ("time", np.arange(T) / spec.fs_hz,
                         {"units": "s", "long_name": "time since the end of the discarded settle_s"}),
                "preset": ("sample", lab["preset"]),
                "grade": ("sample", lab["grade"], {"long_name": f"quality grade ({spec.source})"}),
                "speed_rps": ("sample", lab["speed_rps"], {"units": "rev/s"}),
                "load_nm": ("sample", lab["load_nm"], {"units": "N m"}),
                "draw": ("sample", lab["draw"]),
                "seed": ("sample", np.full(n, spec.seed, dtype=np.int64))},
        attrs=attrs)
    enc = {"signals": {"chunks": (chunk, nch, T)}, "valid": {"chunks": (chunk,)}}
    for c in ("sample", "preset", "grade", "speed_rps", "load_nm", "draw", "seed"):
        enc[c] = {"chunks": (n,)}
    tmp = out.with_name(f".{out.name}.creating-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        with _quiet():
            ds.to_zarr(tmp, mode="w-", compute=False, zarr_format=3, encoding=enc, consolidated=True)
        (tmp / META_DIR / "done").mkdir(parents=True)
        _write_json_atomic(tmp / META_DIR / "store.json",
                           {"format": "gearjax-dataset", "version": 1, "gearjax_version": gearjax.__version__,
                            "spec": spec.to_dict(), "chunk_size": chunk, "n_samples": n,
                            "n_chunks": len(_chunks(n, chunk))})
        os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _prepare(spec: DatasetSpec, out: Path, chunk_size: Optional[int], resume: bool, workers: int) -> int:
    """Validate the output path; returns the chunk size to use. Writes nothing."""
    if chunk_size is not None and (isinstance(chunk_size, bool) or not isinstance(chunk_size, int)
                                   or chunk_size < 1):
        raise ValueError(f"--chunk-size = {chunk_size!r} is outside its valid range [1, inf)")
    if out.exists() or out.is_symlink():
        info = store_info(out)
        if info is None:
            raise ValueError(f"--out {out}: exists and is not a gearjax dataset store; refusing to touch it")
        if not resume:
            raise ValueError(f"--out {out}: store exists; pass --resume to finish it (or choose a new path)")
        if info.get("spec") != spec.to_dict():
            raise ValueError(f"--out {out}: the store was made from a different spec; refusing to resume "
                             f"(diff: {_spec_diff(info.get('spec'), spec.to_dict())})")
        c = int(info["chunk_size"])
        if chunk_size is not None and chunk_size != c:
            raise ValueError(f"--chunk-size = {chunk_size} differs from the store's chunk size {c}")
        if not os.access(out, os.W_OK):
            raise ValueError(f"--out {out}: store is not writable")
        return c
    if out.suffix != ".zarr":
        raise ValueError(f"--out {out}: the store name must end in .zarr")
    _probe_writable(out.parent if str(out.parent) else Path("."), "--out")
    return chunk_size if chunk_size is not None else auto_chunk_size(spec, workers)


def _spec_diff(a, b) -> str:
    a, b = a or {}, b or {}
    fa = {**{k: v for k, v in a.items() if k != "advanced"}, **{f"advanced.{k}": v for k, v in a.get("advanced", {}).items()}}
    fb = {**{k: v for k, v in b.items() if k != "advanced"}, **{f"advanced.{k}": v for k, v in b.get("advanced", {}).items()}}
    keys = sorted(k for k in set(fa) | set(fb) if fa.get(k) != fb.get(k))
    return ", ".join(f"{k}: {fa.get(k)!r} -> {fb.get(k)!r}" for k in keys[:4]) or "?"


def _done_chunks(store: Path) -> dict:
    out = {}
    d = _done_dir(store)
    for f in d.glob("*.json"):
        try:
            rec = json.loads(f.read_text())
            out[int(rec["chunk"])] = rec
        except (OSError, ValueError, KeyError):
            continue                                # unreadable marker: redo that chunk
    return out


def _dir_size(path: Path) -> int:
    tot = 0
    for root, _, files in os.walk(path):
        for f in files:
            try:
                tot += os.path.getsize(os.path.join(root, f))
            except OSError:
                pass
    return tot


def _finalize(store: Path, spec: DatasetSpec, chunks, done: dict) -> int:
    import zarr

    missing = [k for k in range(len(chunks)) if k not in done]
    if missing:
        raise RuntimeError(f"chunks {missing[:5]} not recorded; run again with --resume")
    n_inv = sum(len(done[k]["invalid"]) for k in done)
    with _quiet():
        g = zarr.open_group(str(store), mode="r+")
        g.attrs.update({STATUS_ATTR: "complete", "n_invalid": n_inv})
        zarr.consolidate_metadata(str(store))
    _write_json_atomic(store / META_DIR / "complete.json", {"n_samples": spec.n_samples, "n_invalid": n_inv})
    return n_inv


# ====================================================================== generate
def generate(spec, out, chunk_size: Optional[int] = None, resume: bool = False, workers: Optional[int] = None,
             scheduler: Optional[str] = None, progress: Optional[Callable] = None, log: Optional[Callable] = None,
             max_chunks: Optional[int] = None) -> dict:
    """Simulate every sample of `spec` (DatasetSpec or TOML path) into the zarr store `out`.

    chunk_size: samples per chunk/task (None: `auto_chunk_size`); resume: finish an
    interrupted store of the same spec; workers: local dask processes (None/0: this
    process); scheduler: address of a running dask scheduler (shared filesystem needed);
    progress(done, total): called as samples complete; log(str): per-chunk lines;
    max_chunks: stop after that many new chunks (store left incomplete; for tests).
    Returns a summary dict (samples, invalid, samples_per_s, wall_s, store_bytes, ...).
    """
    if not isinstance(spec, DatasetSpec):
        spec = load_spec(spec)
    out = Path(out)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise ValueError(f"--workers = {workers!r} is outside its valid range [0, inf)")
    if workers and scheduler:
        raise ValueError("--workers and --scheduler are mutually exclusive")
    nw = workers or 1
    chunk = _prepare(spec, out, chunk_size, resume, nw)
    t0 = time.perf_counter()
    if not out.exists():
        _create_store(spec, out, chunk)
    chunks = _chunks(spec.n_samples, chunk)
    done = _done_chunks(out)
    todo = [k for k in range(len(chunks)) if k not in done]
    if max_chunks is not None:
        todo = todo[:max_chunks]
    n_done = sum(chunks[k][1] - chunks[k][0] for k in done)
    n_prev = n_done
    if progress:
        progress(n_done, spec.n_samples)
    sj = spec.to_json()

    def record(rec):
        nonlocal n_done
        done[rec["chunk"]] = rec
        n_done += rec["stop"] - rec["start"]
        if progress:
            progress(n_done, spec.n_samples)
        if log:
            el = time.perf_counter() - t0
            log(f"chunk {rec['chunk'] + 1}/{len(chunks)}: samples {rec['start']}-{rec['stop'] - 1} "
                f"({len(rec['invalid'])} invalid) {rec['seconds']:.1f} s; {n_done}/{spec.n_samples} done, "
                f"{(n_done - n_prev) / max(el, 1e-9):.2f} samples/s")

    if todo and (workers or scheduler):
        _run_dask(str(out), sj, [(k, *chunks[k]) for k in todo], workers, scheduler, record)
    else:
        for k in todo:
            record(_run_chunk(str(out), sj, k, *chunks[k]))
    wall = time.perf_counter() - t0
    complete = len(done) == len(chunks)
    if complete and not (out / META_DIR / "complete.json").is_file():
        n_inv = _finalize(out, spec, chunks, done)
    else:
        n_inv = sum(len(r["invalid"]) for r in done.values())
    new = n_done - n_prev
    return {"store": str(out), "complete": complete, "samples": spec.n_samples, "samples_written_now": new,
            "samples_resumed": n_prev, "invalid": n_inv, "chunks": len(chunks), "chunk_size": chunk,
            "vmap_width": spec.vmap_width, "workers": workers or 0, "scheduler": scheduler,
            "wall_s": wall, "samples_per_s": new / wall if wall > 0 else 0.0,
            "store_bytes": _dir_size(out), "gearjax_version": gearjax.__version__}


def _run_dask(store, sj, tasks, workers, scheduler, record):
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    try:
        if scheduler:
            try:
                client = Client(scheduler, timeout="20s")
            except (OSError, TimeoutError) as e:
                raise ValueError(f"--scheduler {scheduler}: cannot connect ({e})") from None
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, memory_limit=0)
            client = Client(cluster)
        with client:
            tag = uuid.uuid4().hex[:8]
            futs = [client.submit(_run_chunk, store, sj, k, a, b, pure=False, key=f"gearjax-chunk-{k}-{tag}",
                                  retries=1) for k, a, b in tasks]
            for f in as_completed(futs):
                record(f.result())
    finally:
        if cluster is not None:
            cluster.close()


# ====================================================================== reading
def open(path, allow_incomplete: bool = False):
    """The store as an xarray.Dataset (lazy, dask-backed). Raises ValueError if `path`
    is not a gearjax store, or is incomplete (unless allow_incomplete)."""
    import xarray as xr

    path = Path(path)
    if store_info(path) is None:
        raise ValueError(f"{path}: not a gearjax dataset store")
    with _quiet():
        ds = xr.open_zarr(path)
    if ds.attrs.get(STATUS_ATTR) != "complete" and not allow_incomplete:
        raise ValueError(f"{path}: store is incomplete (interrupted?); finish it with `gearjax dataset --resume`")
    return ds


_LABELS = ("sample", "preset", "grade", "speed_rps", "load_nm", "draw", "seed", "valid")


def iter_batches(path, batch_size: int, shuffle: bool = False, seed: int = 0, include_invalid: bool = False,
                 drop_last: bool = False) -> Iterator[dict]:
    """Batches of a complete store as dicts of numpy arrays: "signals" (b, channel, time)
    float32 and the labels sample, preset (str), grade, speed_rps, load_nm, draw, seed,
    valid. Invalid samples are skipped unless include_invalid. shuffle: permutation from
    numpy's default_rng(seed) (one order per seed). No torch dependency: wrap it in an
    IterableDataset, or use `torch.utils.data.DataLoader(list(...), batch_size=None)`."""
    import zarr

    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ValueError(f"batch_size = {batch_size!r} is outside its valid range [1, inf)")
    ds = open(path)
    lab = {k: np.asarray(ds[k].values) for k in _LABELS}
    lab["preset"] = np.asarray([str(x) for x in lab["preset"]])
    with _quiet():
        sig = zarr.open_group(str(path), mode="r")["signals"]
    idx = np.arange(len(lab["sample"])) if include_invalid else np.flatnonzero(lab["valid"])
    if shuffle:
        idx = np.random.default_rng(seed).permutation(idx)
    for a in range(0, len(idx), batch_size):
        b = idx[a:a + batch_size]
        if drop_last and len(b) < batch_size:
            break
        order = np.argsort(b, kind="stable")
        rows = np.asarray(sig.oindex[b[order]])
        out = np.empty_like(rows)
        out[order] = rows
        batch = {"signals": out}
        batch.update({k: v[b] for k, v in lab.items()})
        yield batch
