"""The dataset store: a Zarr v3 group written through xarray, with integrity records.

Layout (Zarr v3: https://zarr-specs.readthedocs.io/en/latest/v3/core/index.html;
xarray region writes: https://docs.xarray.dev/en/stable/user-guide/io.html#appending-to-existing-zarr-stores):
`signals` (sample, channel, time) float32, `valid` (sample,) bool, the per-sample
labels as coordinates, and the spec in the attributes. Zarr chunks along `sample` are
the simulation chunks, so two writers never share a zarr chunk.

Integrity: `STORE/.gearjax/store.json` identifies a gearjax store; a chunk counts as
done only through its marker `STORE/.gearjax/done/<chunk>.json`, written atomically
after its data, which records the SHA-256 (FIPS 180-4) of the chunk's float32 signals
and bool flags, their shape, and the sizes of its encoded zarr chunk files. A cheap
check (`check_chunk(deep=False)`) compares the file sizes; a deep one decodes the
chunk and compares the checksums and the NaN pattern with the flags.

The store is created full-size under `.NAME.zarr.creating-PID-XXXX` and renamed into
place; a run holds `STORE/.gearjax/lock.json` (pid, host) while it writes, and removes
what dead runs left (creation folders, temporary files) before it starts.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import socket
import uuid
import warnings
from pathlib import Path
from typing import Iterator, Optional

import numpy as np

import gearjax
from .._io import temporary_name, write_json
from .spec import DatasetSpec

__all__ = ["META_DIR", "STATUS_ATTR", "store_info", "create_store", "chunk_bounds", "write_chunk", "markers",
           "drop_marker", "StoreView", "chunk_files", "finalize", "mark_incomplete", "locked",
           "remove_dead_leftovers", "store_bytes", "is_complete"]

META_DIR = ".gearjax"
STATUS_ATTR = "gearjax_status"
_QUIET = ("Object at .gearjax is not recognized", "Consolidated metadata is currently not part")
_LABELS = ("sample", "preset", "grade", "speed_rps", "load_nm", "draw", "seed")


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """Silence zarr's notes about the .gearjax folder and consolidated metadata."""
    with warnings.catch_warnings():
        for m in _QUIET:
            warnings.filterwarnings("ignore", message=m)
        yield


def _meta(store) -> Path:
    return Path(store) / META_DIR


def _done_dir(store) -> Path:
    return _meta(store) / "done"


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def store_info(path) -> Optional[dict]:
    """The gearjax metadata of an existing store (None if `path` is not a gearjax store)."""
    info = _read_json(_meta(path) / "store.json")
    return info if isinstance(info, dict) else None


def is_complete(store) -> bool:
    return (_meta(store) / "complete.json").is_file()


def chunk_bounds(n: int, c: int) -> list:
    """Sample ranges [a, b) of the chunks of c samples."""
    return [(a, min(n, a + c)) for a in range(0, n, c)]


# ---------------------------------------------------------------- creation
def _dataset(spec: DatasetSpec, chunk: int):
    """The full-size xarray.Dataset: labels, signals as lazy NaN placeholders."""
    import dask.array as da
    import xarray as xr

    n, nch, T = spec.n_samples, len(spec.channels), spec.n_time
    lab = spec.labels()
    settle = "simulator default (per preset)" if spec.settle_s is None else \
        float(np.ceil(spec.settle_s * spec.fs_hz - 1e-9)) / spec.fs_hz
    attrs = {STATUS_ATTR: "incomplete", "gearjax_version": gearjax.__version__,
             "spec_json": spec.to_json(), "spec_toml": spec.to_toml(), "chunk_size": chunk,
             "fs_hz": spec.fs_hz, "settle_s": settle, "sample_order": "preset, grade, speed_rps, load_nm, draw",
             "key_rule": "draw key = jax.random.fold_in(jax.random.key(seed), sample)",
             "description": "gearjax simulated gear vibration (Cohen et al., Nonlinear Dynamics 2024)"}
    # one dask chunk: nothing is computed (compute=False), and the graph stays O(1)
    signals = da.full((n, nch, T), np.nan, dtype=np.float32, chunks=(n, nch, T))
    return xr.Dataset(
        {"signals": (("sample", "channel", "time"), signals,
                     {"units": "g", "long_name": "acceleration (float64 simulation stored as float32); "
                                                 "NaN where valid is False"}),
         "valid": (("sample",), da.zeros((n,), dtype=bool, chunks=(n,)),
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
                "seed": ("sample", np.full(n, spec.seed, dtype=np.int64)),
                **{k: ("sample", v, _label_attrs(k)) for k, v in lab.items() if k not in _LABELS}},
        attrs=attrs)


#: units of the optional axes' labels (the name's suffix otherwise)
_UNITS = {"_um": "um", "_mm": "mm", "_deg": "deg", "_db": "dB", "_hz": "Hz", "_rps": "rev/s", "_pct": "%",
          "_n_per_m": "N/m", "_nm_per_rad": "N m/rad"}


def _label_attrs(name: str) -> dict:
    """Attributes of an optional axis' label (units from the name, where it has one)."""
    if name.startswith("fault"):
        desc = {"fault": "index into the spec's faults list", "fault_type": "fault type ('healthy': none)",
                "fault_wheel": "faulted wheel ('' if healthy)", "fault_tooth": "faulted tooth (NaN if healthy)"}
        attrs = {"long_name": desc.get(name, f"fault size {name[6:]} (NaN where the fault has none)")}
    else:
        attrs = {"long_name": f"spec axis {name}"}
    for suffix, unit in _UNITS.items():
        if name.endswith(suffix):
            attrs["units"] = unit
    return attrs


def _creating_prefix(out: Path) -> str:
    return f".{out.name}.creating-"


def create_store(spec: DatasetSpec, out: Path, chunk: int) -> None:
    """Create the full-size store (labels written, signals pending) under a temporary
    name, locked by this process, then rename it into place (no half-created store at
    `out`; a killed creation leaves a folder that `remove_dead_leftovers` removes)."""
    out = Path(out)
    n, nch, T = spec.n_samples, len(spec.channels), spec.n_time
    enc = {"signals": {"chunks": (chunk, nch, T)}, "valid": {"chunks": (chunk,)}}
    enc.update({c: {"chunks": (n,)} for c in _LABELS + tuple(k for k in spec.labels([0]) if k not in _LABELS)})
    tmp = out.with_name(f"{_creating_prefix(out)}{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        with quiet():
            _dataset(spec, chunk).to_zarr(tmp, mode="w-", compute=False, zarr_format=3, encoding=enc,
                                          consolidated=True)
        _done_dir(tmp).mkdir(parents=True)
        write_json(_meta(tmp) / "lock.json", _me())
        write_json(_meta(tmp) / "store.json",
                   {"format": "gearjax-dataset", "version": 1, "gearjax_version": gearjax.__version__,
                    "spec": spec.to_dict(), "chunk_size": chunk, "n_samples": n,
                    "n_chunks": len(chunk_bounds(n, chunk))})
        _publish(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _publish(tmp: Path, out: Path) -> None:
    try:
        os.rename(tmp, out)                    # atomic; fails if another run created `out` meanwhile
    except OSError as e:
        raise ValueError(f"--out {out}: cannot create the store ({e.strerror}); another run created it?") from None


# ---------------------------------------------------------------- processes, lock, leftovers
def _me() -> dict:
    return {"pid": os.getpid(), "host": socket.gethostname()}


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def _pid_of(name: str, marker: str) -> Optional[int]:
    """The pid in a temporary name `...{marker}PID-XXXX...` (None if there is none)."""
    try:
        return int(name.split(marker, 1)[1].split("-", 1)[0])
    except (IndexError, ValueError):
        return None


def remove_dead_leftovers(out: Path) -> list:
    """Remove `.NAME.zarr.creating-PID-*` folders next to `out` whose process is gone."""
    out = Path(out)
    parent = out.parent if str(out.parent) else Path(".")
    gone = []
    for d in parent.glob(_creating_prefix(out) + "*"):
        pid = _pid_of(d.name, ".creating-")
        if pid is not None and not _pid_alive(pid):
            shutil.rmtree(d, ignore_errors=True)
            gone.append(d.name)
    return gone


def _clean_temporaries(store: Path) -> None:
    """Remove what killed writers left inside the store: zarr's `*.partial` chunk files
    and `gearjax._io` temporaries of dead processes (called under the lock)."""
    for f in store.rglob("*.partial"):
        f.unlink(missing_ok=True)
    for d in (_meta(store), _done_dir(store)):
        for f in d.glob(".*.tmp-*"):
            pid = _pid_of(f.name, ".tmp-")
            if pid is None or not _pid_alive(pid):
                f.unlink(missing_ok=True)


def _link_new(path: Path, obj) -> bool:
    """Create `path` holding obj, complete or not at all; False if it exists."""
    tmp = temporary_name(path)
    write_json(tmp, obj)
    try:
        os.link(tmp, path)                     # atomic, and fails if path exists
        return True
    except FileExistsError:
        return False
    finally:
        tmp.unlink(missing_ok=True)


def _take_lock(store: Path, option: str) -> dict:
    path, me = _meta(store) / "lock.json", _me()
    for _ in range(3):
        if _link_new(path, me):
            return me
        owner = _read_json(path)
        if owner == me:                        # taken when this process created the store
            return me
        if isinstance(owner, dict) and owner.get("host") != me["host"]:
            raise ValueError(f"{option} {store}: locked by a run on host {owner.get('host')} (pid "
                             f"{owner.get('pid')}); if that run is dead, delete {path}")
        if isinstance(owner, dict) and _pid_alive(int(owner.get("pid", -1))):
            raise ValueError(f"{option} {store}: being written by process {owner.get('pid')}; "
                             f"wait for it to finish or stop it")
        path.unlink(missing_ok=True)           # a dead run's lock
    raise ValueError(f"{option} {store}: another run took the lock")


@contextlib.contextmanager
def locked(store, option: str = "--out") -> Iterator[None]:
    """Hold the store's writer lock (taken over from a dead holder on this host); on
    entry, remove the temporaries of dead writers."""
    store = Path(store)
    me = _take_lock(store, option)
    try:
        _clean_temporaries(store)
        yield
    finally:
        if _read_json(_meta(store) / "lock.json") == me:
            (_meta(store) / "lock.json").unlink(missing_ok=True)


# ---------------------------------------------------------------- chunks
def chunk_files(store, k: int) -> dict:
    """Paths of chunk k's encoded zarr chunk files: {"signals": Path, "valid": Path}."""
    return StoreView(store).files(k)


def _size(path: Path) -> Optional[int]:
    try:
        return path.stat().st_size
    except FileNotFoundError:
        return None          # zarr does not write a chunk that equals the fill value


def _digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def write_chunk(store, k: int, a: int, b: int, signals: np.ndarray, valid: np.ndarray, **extra) -> dict:
    """Write chunk k = samples [a, b) (float32 signals, bool flags) by region, then its
    marker with the checksums and file sizes; returns the marker record."""
    import xarray as xr

    signals = np.asarray(signals, dtype="<f4")
    valid = np.asarray(valid, dtype=bool)
    ds = xr.Dataset({"signals": (("sample", "channel", "time"), signals), "valid": (("sample",), valid)})
    with quiet():
        ds.to_zarr(store, region={"sample": slice(a, b)}, mode="r+", consolidated=False)
    files = chunk_files(store, k)
    rec = {"chunk": k, "start": a, "stop": b, "invalid": [int(a + i) for i in np.flatnonzero(~valid)],
           "shape": list(signals.shape), "signals_sha256": _digest(signals), "valid_sha256": _digest(valid),
           "file_bytes": {name: _size(p) for name, p in files.items()}, **extra, **_me()}
    write_json(_done_dir(store) / f"{k:06d}.json", rec)
    return rec


def markers(store) -> dict:
    """chunk -> marker record of every readable marker."""
    out = {}
    for f in _done_dir(store).glob("[0-9]*.json"):
        rec = _read_json(f)
        if isinstance(rec, dict) and isinstance(rec.get("chunk"), int):
            out[rec["chunk"]] = rec
    return out


def drop_marker(store, k: int) -> None:
    (_done_dir(store) / f"{k:06d}.json").unlink(missing_ok=True)


class StoreView:
    """Read access to a store's chunks, for checks and for the reader."""

    def __init__(self, store):
        import zarr

        self.path = Path(store)
        info = store_info(store) or {}
        with quiet():
            g = zarr.open_group(str(store), mode="r")
            self.signals, self.valid = g["signals"], g["valid"]
        self.chunk_size = int(info.get("chunk_size", self.signals.chunks[0]))
        self.bounds = chunk_bounds(self.signals.shape[0], self.chunk_size)

    def files(self, k: int) -> dict:
        """Paths of chunk k's encoded zarr chunk files (Zarr v3 chunk key encoding)."""
        return {name: self.path / name / arr.metadata.encode_chunk_key((k,) + (0,) * (arr.ndim - 1))
                for name, arr in (("signals", self.signals), ("valid", self.valid))}

    def describe(self, k: int) -> str:
        a, b = self.bounds[k]
        return f"chunk {k} (samples {a}-{b - 1})"

    def read(self, k: int) -> tuple:
        """(signals, valid) of chunk k, decoded (ValueError naming the chunk if unreadable)."""
        a, b = self.bounds[k]
        try:
            with quiet():
                return np.asarray(self.signals[a:b]), np.asarray(self.valid[a:b])
        except Exception as e:                      # codec errors of a torn chunk file
            raise ValueError(f"{self.describe(k)}: unreadable ({type(e).__name__}: {e})") from None

    def read_checked(self, k: int, rec: dict) -> tuple:
        """`read`, then the data compared with the marker (ValueError naming the chunk)."""
        y, v = self.read(k)
        problem = _content_problem(y, v, rec)
        if problem:
            raise ValueError(f"{self.describe(k)}: {problem}")
        return y, v

    def check(self, k: int, rec: Optional[dict], deep: bool = True) -> Optional[str]:
        """What is wrong with chunk k (None if nothing): its marker, file sizes, and if
        deep its decoded data (shape, checksums, NaN exactly where not valid)."""
        a, b = self.bounds[k]
        if rec is None:
            return "not recorded (no marker)"
        if (rec.get("start"), rec.get("stop")) != (a, b) or "signals_sha256" not in rec:
            return "marker does not match the store (range or checksum missing)"
        for name, p in self.files(k).items():
            want = rec.get("file_bytes", {}).get(name)
            if _size(p) != want:
                state = "missing" if _size(p) is None else f"{_size(p)} bytes"
                return f"{name} chunk file {state}, marker says {want} bytes"
        if deep:
            try:
                self.read_checked(k, rec)
            except ValueError as e:
                return str(e).split(": ", 1)[1]
        return None


def _content_problem(y: np.ndarray, v: np.ndarray, rec: dict) -> Optional[str]:
    if list(y.shape) != rec.get("shape"):
        return f"shape {list(y.shape)}, marker says {rec.get('shape')}"
    if _digest(y) != rec["signals_sha256"] or _digest(v) != rec["valid_sha256"]:
        return "checksum mismatch"
    a = rec["start"]
    if [int(a + i) for i in np.flatnonzero(~v)] != rec.get("invalid"):
        return "valid flags differ from the marker"
    with np.errstate(invalid="ignore"):
        if not np.all(np.isfinite(y[v])) or not np.all(np.isnan(y[~v])):
            return "non-finite values in valid samples (or finite values in invalid ones)"
    return None


# ---------------------------------------------------------------- status
def _set_status(store, status: str, **attrs) -> None:
    import zarr

    with quiet():
        g = zarr.open_group(str(store), mode="r+")
        g.attrs.update({STATUS_ATTR: status, **attrs})
        zarr.consolidate_metadata(str(store))


def mark_incomplete(store) -> None:
    """Before chunks of a finished store are rewritten: readers refuse it meanwhile."""
    (_meta(store) / "complete.json").unlink(missing_ok=True)
    _set_status(store, "incomplete")


def finalize(store, spec: DatasetSpec, records: dict) -> int:
    """Mark a store whose every chunk is recorded as complete; returns the invalid count."""
    n_inv = sum(len(r["invalid"]) for r in records.values())
    _set_status(store, "complete", n_invalid=n_inv)
    write_json(_meta(store) / "complete.json", {"n_samples": spec.n_samples, "n_invalid": n_inv})
    return n_inv


def store_bytes(path) -> int:
    tot = 0
    for root, _, files in os.walk(path):
        for f in files:
            with contextlib.suppress(OSError):
                tot += os.path.getsize(os.path.join(root, f))
    return tot
