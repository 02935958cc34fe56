"""The dataset store: a Zarr v3 group written through xarray, with integrity records.

Layout (Zarr v3: https://zarr-specs.readthedocs.io/en/latest/v3/core/index.html;
xarray region writes: https://docs.xarray.dev/en/stable/user-guide/io.html#appending-to-existing-zarr-stores):
`signals` (sample, channel, time) float32, `valid` (sample,) bool, the per-sample
labels as coordinates, and the spec in the attributes. Zarr chunks along `sample` are
the simulation chunks, so two writers never share a zarr chunk.

Integrity: `STORE/.gearjax/store.json` identifies a gearjax store; a chunk counts as
done only through its marker `STORE/.gearjax/done/<chunk>.json`, written atomically
after its data, which records the SHA-256 (FIPS 180-4) of the chunk's float32 signals
and bool flags, their shape, and the sizes and SHA-256 of its encoded zarr chunk files.
A cheap check (`check_chunk(deep=False)`) compares the file sizes; a deep one decodes
the chunk and compares the checksums and the NaN pattern with the flags. When the store
completes, `finalize` rewrites the metadata, labels and coordinates from the spec and
writes `STORE/.gearjax/manifest.json`: the size and SHA-256 of every file of the store
(every array's chunks and `zarr.json`, the root `zarr.json` with the attributes and the
consolidated metadata, the markers, `store.json`, `complete.json`), the arrays' shapes,
chunks and dtypes and the root attributes, and the SHA-256 of its own content.
`check_store` compares a store with it; `restore_from_spec` rewrites what the spec
determines. Files that cannot matter (the writer's lock, temporaries of killed writers)
are left out (`is_scratch`).

The store is created full-size under `.NAME.zarr.creating-PID-XXXX` and renamed into
place; a run holds `STORE/.gearjax/lock.json` (pid, host) while it writes, and removes
what dead runs left (creation folders, temporary files) before it starts.
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import shutil
import socket
import tempfile
import uuid
import warnings
from pathlib import Path
from typing import Iterator, Optional

import numpy as np

import gearjax
from ..._io import temporary_name, write_json, write_text
from ..spec import DatasetSpec


META_DIR = ".gearjax"
STATUS_ATTR = "gearjax_status"
_QUIET = ("Object at .gearjax is not recognized", "Consolidated metadata is currently not part")
_LABELS = ("sample", "preset", "grade", "speed_rps", "load_nm", "draw", "seed")
_COORDS = ("sample", "channel", "time")
_DATA = ("signals", "valid")           # written chunk by chunk; recorded by the markers
MANIFEST = "manifest.json"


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
    """Finished: its completion record and its manifest are written (`finalize`)."""
    return (_meta(store) / "complete.json").is_file() and (_meta(store) / MANIFEST).is_file()


def chunk_bounds(n: int, c: int) -> list:
    """Sample ranges [a, b) of the chunks of c samples."""
    return [(a, min(n, a + c)) for a in range(0, n, c)]


# ---------------------------------------------------------------- creation
def _dataset(spec: DatasetSpec, chunk: int, version: Optional[str] = None):
    """The full-size xarray.Dataset: labels, signals as lazy NaN placeholders (version:
    the gearjax version recorded, this one by default)."""
    import dask.array as da
    import xarray as xr

    n, nch, T = spec.n_samples, len(spec.channels), spec.n_time
    lab = spec.labels()
    settle = "simulator default (per preset)" if spec.settle_s is None else \
        float(np.ceil(spec.settle_s * spec.fs_hz - 1e-9)) / spec.fs_hz
    attrs = {STATUS_ATTR: "incomplete", "gearjax_version": version or gearjax.__version__,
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


def _write_skeleton(spec: DatasetSpec, chunk: int, path: Path, version: Optional[str] = None, **status) -> None:
    """Write the zarr part of a store determined by the spec (every `zarr.json`, the
    labels and coordinates; no signals or flags) at `path`; status: `_set_status`'s."""
    n, nch, T = spec.n_samples, len(spec.channels), spec.n_time
    enc = {"signals": {"chunks": (chunk, nch, T)}, "valid": {"chunks": (chunk,)}}
    enc.update({c: {"chunks": (n,)} for c in _LABELS + tuple(k for k in spec.labels([0]) if k not in _LABELS)})
    with quiet():
        _dataset(spec, chunk, version).to_zarr(path, mode="w-", compute=False, zarr_format=3, encoding=enc,
                                               consolidated=True)
    if status:
        _set_status(path, **status)


def _creating_prefix(out: Path) -> str:
    return f".{out.name}.creating-"


def create_store(spec: DatasetSpec, out: Path, chunk: int) -> None:
    """Create the full-size store (labels written, signals pending) under a temporary
    name, locked by this process, then rename it into place (no half-created store at
    `out`; a killed creation leaves a folder that `remove_dead_leftovers` removes)."""
    out = Path(out)
    n = spec.n_samples
    tmp = out.with_name(f"{_creating_prefix(out)}{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        _write_skeleton(spec, chunk, tmp)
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
    and `gearjax._io` temporaries of dead processes, anywhere in it (called under the lock)."""
    for f in store.rglob("*.partial"):
        f.unlink(missing_ok=True)
    for f in store.rglob(".*.tmp-*"):
        pid = _pid_of(f.name, ".tmp-")
        if f.is_file() and (pid is None or not _pid_alive(pid)):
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


_HELD: dict = {}                       # stores whose lock this process holds: depth


@contextlib.contextmanager
def locked(store, option: str = "--out") -> Iterator[None]:
    """Hold the store's writer lock (taken over from a dead holder on this host); on
    entry, remove the temporaries of dead writers. Reentrant within a process."""
    store = Path(store)
    key = str(store.resolve())
    if _HELD.get(key):
        _HELD[key] += 1
        try:
            yield
        finally:
            _HELD[key] -= 1
        return
    me = _take_lock(store, option)
    _HELD[key] = 1
    try:
        _clean_temporaries(store)
        yield
    finally:
        _HELD.pop(key, None)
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


def _file_sha(path: Path) -> Optional[str]:
    """SHA-256 of a file's bytes (None if it does not exist)."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except FileNotFoundError:
        return None
    return h.hexdigest()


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
           "file_bytes": {name: _size(p) for name, p in files.items()},
           "file_sha256": {name: _file_sha(p) for name, p in files.items()}, **extra, **_me()}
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

    def read_valid_checked(self, k: int, rec: dict) -> np.ndarray:
        """Chunk k's flags, decoded and compared with the marker (ValueError naming the chunk)."""
        a, b = self.bounds[k]
        try:
            with quiet():
                v = np.asarray(self.valid[a:b])
        except Exception as e:                      # noqa: BLE001 (codec errors of a torn chunk file)
            raise ValueError(f"{self.describe(k)}: valid flags unreadable ({type(e).__name__}: {e})") from None
        if _digest(v) != rec.get("valid_sha256") or [int(a + i) for i in np.flatnonzero(~v)] != rec.get("invalid"):
            raise ValueError(f"{self.describe(k)}: valid flags differ from the marker (checksum mismatch)")
        return v

    def read_checked(self, k: int, rec: dict) -> tuple:
        """`read`, then the data compared with the marker (ValueError naming the chunk)."""
        y, v = self.read(k)
        problem = _content_problem(y, v, rec)
        if problem:
            raise ValueError(f"{self.describe(k)}: {problem}")
        return y, v

    def check(self, k: int, rec: Optional[dict], deep: bool = True, sha=None) -> Optional[str]:
        """What is wrong with chunk k (None if nothing): its marker, file sizes, and if
        deep its decoded data (shape, checksums, NaN exactly where not valid) and its
        files' SHA-256 (sha: the hash function, default `_file_sha`)."""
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
            for name, p in self.files(k).items():      # the encoded bytes (markers since the manifest)
                want = rec.get("file_sha256", {}).get(name, "")
                if want != "" and (sha or _file_sha)(p) != want:
                    return f"{name} chunk file {self.path.name}/{_rel(self.path, p)}: SHA-256 differs from its marker"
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
    (_meta(store) / MANIFEST).unlink(missing_ok=True)
    with contextlib.suppress(Exception):       # a damaged root zarr.json: rewritten by the repair
        _set_status(store, "incomplete")


def finalize(store, spec: DatasetSpec, records: dict) -> int:
    """Mark a store whose every chunk is recorded as complete: its metadata, labels and
    coordinates rewritten from the spec where they differ (status "complete"), then the
    completion record and the manifest. Returns the invalid count."""
    store = Path(store)
    n_inv = sum(len(r["invalid"]) for r in records.values())
    info = store_info(store) or {}
    _sync_from_spec(store, spec, int(info["chunk_size"]), info.get("gearjax_version"), status="complete",
                    n_invalid=n_inv)
    write_json(_meta(store) / "complete.json", {"n_samples": spec.n_samples, "n_invalid": n_inv})
    write_manifest(store)
    return n_inv


# ---------------------------------------------------------------- manifest and store checks
def _rel(store: Path, p: Path) -> str:
    return Path(p).relative_to(store).as_posix()


def is_scratch(rel: str) -> bool:
    """A file that cannot matter (left out of the manifest and its checks): the writer's
    lock `.gearjax/lock.json` (read only by writers, taken over from a dead holder), and
    zarr's `*.partial` files and `gearjax._io` temporaries (`.NAME.tmp-PID-XXXX`) of killed
    writers (never read; the next writer removes them)."""
    name = rel.rsplit("/", 1)[-1]
    return rel == f"{META_DIR}/lock.json" or name.endswith(".partial") or (name.startswith(".") and ".tmp-" in name)


def _files(store: Path) -> dict:
    """rel -> Path of every file of the store that matters, the manifest excepted."""
    out = {}
    for root, dirs, files in os.walk(store):
        dirs.sort()
        for f in sorted(files):
            rel = _rel(store, Path(root) / f)
            if rel != f"{META_DIR}/{MANIFEST}" and not is_scratch(rel):
                out[rel] = Path(root) / f
    return out


def _canonical(obj) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()


def _array_meta(doc) -> dict:
    """shape, chunks, dtype of a zarr.json array document."""
    doc = doc if isinstance(doc, dict) else {}
    grid = doc.get("chunk_grid") if isinstance(doc.get("chunk_grid"), dict) else {}
    return {"shape": doc.get("shape"), "chunks": (grid.get("configuration") or {}).get("chunk_shape"),
            "dtype": doc.get("data_type")}


def _is_data_chunk(rel: str) -> bool:
    parts = rel.split("/")
    return parts[0] in _DATA and len(parts) > 2 and parts[1] == "c"


def write_manifest(store) -> dict:
    """Write `.gearjax/manifest.json` for the store as it is (module doc); the data chunk
    files' SHA-256 are taken from their markers where the sizes agree (the bytes as
    written), the others read. A tool that changes a finished store on purpose (adds an
    array) calls it afterwards. Returns the manifest's content."""
    store = Path(store)
    view, known = StoreView(store), {}
    for k, rec in markers(store).items():
        if 0 <= k < len(view.bounds):
            for name, p in view.files(k).items():
                sha = (rec.get("file_sha256") or {}).get(name)
                if sha and _size(p) == (rec.get("file_bytes") or {}).get(name):
                    known[_rel(store, p)] = sha
    files = {rel: [p.stat().st_size, known.get(rel) or _file_sha(p)] for rel, p in _files(store).items()}
    root = json.loads((store / "zarr.json").read_text())
    meta = (root.get("consolidated_metadata") or {}).get("metadata") or {}
    body = {"format": "gearjax-manifest", "version": 1, "algorithm": "sha256", "files": files,
            "arrays": {n: _array_meta(d) for n, d in meta.items() if d.get("node_type") == "array"},
            "attributes": root.get("attributes", {})}
    write_text(_meta(store) / MANIFEST, _canonical({**body, "self_sha256": hashlib.sha256(_canonical(body)).hexdigest()})
               .decode())
    return body


def _read_manifest(store: Path) -> tuple:
    """(manifest, None), or (None, what is wrong with it)."""
    rel = f"{META_DIR}/{MANIFEST}"
    try:
        doc = json.loads((store / rel).read_bytes())
    except FileNotFoundError:
        return None, f"manifest ({rel}): missing (the store's completion was not recorded, or it was deleted)"
    except (OSError, ValueError) as e:
        return None, f"manifest ({rel}): unreadable ({type(e).__name__})"
    files = doc.get("files") if isinstance(doc, dict) else None
    if not isinstance(files, dict) or not all(isinstance(v, list) and len(v) == 2 for v in files.values()):
        return None, f"manifest ({rel}): not a gearjax manifest"
    body = {k: v for k, v in doc.items() if k != "self_sha256"}
    if hashlib.sha256(_canonical(body)).hexdigest() != doc.get("self_sha256"):
        return None, f"manifest ({rel}): its content differs from its own SHA-256 (damaged)"
    return doc, None


def _kind(name: str) -> str:
    return "array" if name in _DATA else "coordinate" if name in _COORDS else "label"


def _what(rel: str) -> str:
    """A store file in words: 'label grade: chunk 0 (grade/c/0)', 'marker of chunk 1 (...)'."""
    parts = rel.split("/")
    if rel == "zarr.json":
        return "root metadata (zarr.json: attributes, consolidated metadata)"
    if parts[0] == META_DIR:
        if len(parts) == 3 and parts[1] == "done" and parts[2][:6].isdigit():
            return f"marker of chunk {int(parts[2][:6])} ({rel})"
        return {"store.json": f"store identity and spec ({rel})", "complete.json": f"completion record ({rel})",
                MANIFEST: f"manifest ({rel})"}.get(parts[-1], rel)
    name = parts[0]
    if parts[1:] == ["zarr.json"]:
        return f"{_kind(name)} {name}: metadata ({rel})"
    if len(parts) > 2 and parts[1] == "c":
        return f"{_kind(name)} {name}: chunk {','.join(parts[2:])} ({rel})"
    return f"{_kind(name)} {name}: {rel}"


def _detail(path: Path, rel: str, man: dict, size: int) -> str:
    """How a file differs from the manifest (for metadata: which field)."""
    if rel == "zarr.json" or rel.endswith("/zarr.json"):
        try:
            doc = json.loads(path.read_bytes())
        except (OSError, ValueError) as e:
            return f"unreadable ({type(e).__name__})"
        diffs = []
        if rel == "zarr.json":
            have, want = doc.get("attributes") or {}, man.get("attributes") or {}
            diffs += [f"attribute {k} differs from the manifest" for k in sorted(set(have) | set(want))
                      if have.get(k) != want.get(k)]
            meta = ((doc.get("consolidated_metadata") or {}).get("metadata") or {})
            pairs = [(f"consolidated metadata of {n}: ", _array_meta(meta.get(n)), m)
                     for n, m in (man.get("arrays") or {}).items()]
        else:
            pairs = [("", _array_meta(doc), (man.get("arrays") or {}).get(rel.rsplit("/", 1)[0]) or {})]
        for pre, have, want in pairs:
            diffs += [f"{pre}{k} {have.get(k)}, the manifest says {want.get(k)}" for k in ("shape", "chunks", "dtype")
                      if have.get(k) != want.get(k)]
        if diffs:
            return "; ".join(diffs)
    have = path.stat().st_size
    return f"{have} bytes, the manifest says {size}" if have != size else "content differs from the manifest (SHA-256)"


def _findings(store: Path, reading: bool = False, sha=_file_sha) -> list:
    """[(file, problem)] of the store against its manifest (file None: the manifest
    itself). reading: only what the readers check this way (not the data chunks and
    markers, which they check chunk by chunk, nor files the manifest does not list).
    sha: the hash function (`check_store` shares one memo with its chunk checks)."""
    man, problem = _read_manifest(store)
    if man is None:
        return [(f"{META_DIR}/{MANIFEST}", problem)]
    want = man["files"]
    if reading:
        want = {r: v for r, v in want.items() if not _is_data_chunk(r) and not r.startswith(f"{META_DIR}/done/")}
        have = {r: store / r for r in want if (store / r).is_file()}
    else:
        have = _files(store)
    out, gone = [], [r for r in want if r not in have]
    for name in sorted({r.split("/")[0] for r in gone if "/" in r and not r.startswith(META_DIR + "/")}):
        mine = [r for r in want if r.split("/")[0] == name]
        if all(r in gone for r in mine):                   # the whole array
            out += [(r, None) for r in mine[1:]]
            out.append((mine[0], f"{_kind(name)} {name}: deleted (its {len(mine)} files are missing: "
                                 f"{', '.join(mine[:3])}{', ...' if len(mine) > 3 else ''})"))
    named = {r for r, _ in out}
    out += [(r, f"{_what(r)}: missing") for r in gone if r not in named]
    for rel, (size, want_sha) in want.items():
        p = have.get(rel)
        if p is not None and (p.stat().st_size != size or sha(p) != want_sha):
            out.append((rel, f"{_what(rel)}: {_detail(p, rel, man, size)}"))
    if not reading:
        out += [(r, f"{_what(r)}: not in the manifest (not part of the store as it was completed)")
                for r in have if r not in want]
    return out


def manifest_problems(store, reading: bool = False) -> list:
    """One line per file that differs from the manifest (module doc; reading: `_findings`)."""
    return [m for _, m in _findings(Path(store), reading) if m]


def unreadable_array(store) -> Optional[str]:
    """The first metadata file or chunk that zarr cannot read, in words ('coordinate
    time: chunk 0 (time/c/0): unreadable (RuntimeError: ...)'); None if all read. Reads
    the whole store: for error messages."""
    import zarr

    store = Path(store)
    names = sorted(d.name for d in store.iterdir() if d.is_dir() and d.name != META_DIR) if store.is_dir() else []
    for name in names:
        try:
            with quiet():
                arr = zarr.open_array(str(store / name), mode="r")
        except Exception as e:                                 # noqa: BLE001 (any codec / parse error)
            return f"{_what(name + '/zarr.json')}: unreadable ({type(e).__name__}: {e})"
        for idx in np.ndindex(*arr.cdata_shape):
            sel = tuple(slice(i * c, (i + 1) * c) for i, c in zip(idx, arr.chunks))
            try:
                with quiet():
                    arr[sel]
            except Exception as e:                             # noqa: BLE001
                return f"{_what(name + '/' + arr.metadata.encode_chunk_key(idx))}: unreadable ({type(e).__name__}: {e})"
    try:
        with quiet():
            zarr.open_group(str(store), mode="r")
    except Exception as e:                                     # noqa: BLE001
        return f"{_what('zarr.json')}: unreadable ({type(e).__name__}: {e})"
    return None


def check_store(store, option: str = "--verify") -> dict:
    """Check every file of a store against its manifest and every chunk deeply (marker,
    sizes, decoding, shape, checksums, NaN exactly where not valid); never raises for a
    damaged store (ValueError only for a folder that is no gearjax store). Returns the
    report of `gearjax.datasets.verify`: `complete` only for a finished store with
    nothing wrong; `problems`, one line each, and `damaged_files` beside the chunks'."""
    store = Path(store)
    info = store_info(store)
    problems, damaged = [], []
    if info is None:
        if not _meta(store).is_dir():
            raise ValueError(f"{option} {store}: not a gearjax dataset store")
        problems.append(f"{_what(META_DIR + '/store.json')}: unreadable or missing (it cannot be recomputed)")
        damaged.append(f"{META_DIR}/store.json")
        info = {}
    try:
        view = StoreView(store)
        bounds = view.bounds
    except Exception as e:                                     # noqa: BLE001
        view = None
        n, c = info.get("n_samples"), info.get("chunk_size")
        bounds = chunk_bounds(n, c) if isinstance(n, int) and isinstance(c, int) and c > 0 else []
        problems.append(unreadable_array(store) or f"zarr metadata unreadable ({type(e).__name__})")
    recs = markers(store)
    good, bad = {}, {}
    sha = functools.lru_cache(maxsize=None)(_file_sha)   # each file hashed once: by its chunk's check or the manifest's
    for k in [k for k in range(len(bounds)) if k in recs]:
        try:
            problem = view.check(k, recs[k], deep=True, sha=sha) if view else "unreadable (the store's zarr metadata)"
        except Exception as e:                                 # noqa: BLE001 (a marker altered into nonsense)
            problem = f"marker unusable ({type(e).__name__})"
        if problem is None:
            good[k] = recs[k]
        else:
            bad[k] = problem
    pending = [k for k in range(len(bounds)) if k not in recs]
    recorded = (_meta(store) / "complete.json").is_file()
    if recorded or (_meta(store) / MANIFEST).exists():
        for rel, m in _findings(store, sha=sha):
            damaged.append(rel)
            if m:
                problems.append(m)
    if not recorded:
        problems.append(f"{_what(META_DIR + '/complete.json')}: missing: the store is not complete")
    rows = [{"chunk": k, "start": a, "stop": b,
             "status": "ok" if k in good else ("failed" if k in bad else "missing"),
             "problem": bad.get(k, "not recorded (no marker)" if k in pending else None), "repaired": False}
            for k, (a, b) in enumerate(bounds)]
    return {"store": str(store), "chunks": len(bounds), "ok": len(good), "failed": sorted(bad), "missing": pending,
            "repaired": [], "files_restored": [], "problems": problems, "damaged_files": sorted(set(damaged)),
            "complete": recorded and not problems and not bad and not pending, "per_chunk": rows}


def _spec_names(spec: DatasetSpec) -> set:
    """The arrays a store of this spec has (what `restore_from_spec` can rewrite)."""
    return set(_DATA) | set(_COORDS) | set(_LABELS) | set(spec.labels([0]))


def repair_refusal(store, report: dict) -> Optional[str]:
    """What the repair of a checked store (`check_store`'s report) cannot recompute, in
    words (None: everything can be): the store's identity and spec `.gearjax/store.json`,
    and files of arrays the spec does not define."""
    store = Path(store)
    info = store_info(store)
    sj = f"{META_DIR}/store.json"
    if info is None or sj in report["damaged_files"]:
        return (f"{_what(sj)} is damaged and cannot be recomputed (it is the source of the spec that everything "
                f"else is recomputed from); rebuild the store with `gearjax dataset --spec SPEC --out NEW.zarr`")
    try:
        spec = DatasetSpec.from_dict(info["spec"])
    except (KeyError, TypeError, ValueError) as e:
        return f"{_what(sj)}: its spec is unusable ({e}); it cannot be recomputed"
    if f"{META_DIR}/{MANIFEST}" in report["damaged_files"] and (_meta(store) / "complete.json").is_file():
        # nothing to hold store.json against but the root attributes
        try:
            attrs = json.loads((store / "zarr.json").read_bytes()).get("attributes", {})
            if DatasetSpec.from_dict(json.loads(attrs["spec_json"])) != spec:
                return (f"{_what(sj)} and the root attribute spec_json disagree and the manifest is damaged: "
                        f"which spec is right cannot be told; rebuild the store")
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            pass                                    # the root metadata is rewritten from store.json
    names = _spec_names(spec)
    alien = [r for r in report["damaged_files"] if r.split("/")[0] not in names | {META_DIR, "zarr.json"}]
    if alien:
        return f"{_what(alien[0])}: not recomputable from the spec (not an array of this spec's stores)"
    return None


def _sync_from_spec(store: Path, spec: DatasetSpec, chunk: int, version: Optional[str], **status) -> tuple:
    """Rewrite (atomically) every file the spec determines (`_write_skeleton`) that is
    missing or differs in the store; returns (their paths, the paths of all such files)."""
    changed, every = [], []
    with tempfile.TemporaryDirectory(prefix="gearjax-skeleton-") as d:
        sk = Path(d) / "s.zarr"
        _write_skeleton(spec, chunk, sk, version, **status)
        for rel, src in _files(sk).items():
            every.append(rel)
            dst, data = store / rel, src.read_bytes()
            if dst.is_file() and dst.read_bytes() == data:
                continue
            dst.parent.mkdir(parents=True, exist_ok=True)
            tmp = temporary_name(dst)
            try:
                tmp.write_bytes(data)
                os.replace(tmp, dst)
            finally:
                tmp.unlink(missing_ok=True)
            changed.append(rel)
    return sorted(changed), set(every)


def restore_from_spec(store, report: dict) -> list:
    """Under the lock, for `--repair` (after `repair_refusal`): mark the store incomplete,
    rewrite its metadata, labels and coordinates from the spec where they differ, drop
    the marker of every chunk whose files or marker the check found damaged (the runner
    recomputes them) and remove files that are no part of the store. Returns the paths
    rewritten or removed."""
    store = Path(store)
    info = store_info(store)
    spec = DatasetSpec.from_dict(info["spec"])
    n_chunks = len(chunk_bounds(spec.n_samples, int(info["chunk_size"])))
    mark_incomplete(store)
    done, skeleton = _sync_from_spec(store, spec, int(info["chunk_size"]), info.get("gearjax_version"))
    if "zarr.json" not in report["damaged_files"]:
        done = [r for r in done if r != "zarr.json"]      # only its status, set to incomplete
    for rel in report["damaged_files"]:
        parts, p = rel.split("/"), store / rel
        k = None
        if _is_data_chunk(rel):
            k = int(parts[2]) if parts[2].isdigit() else None
        elif len(parts) == 3 and parts[:2] == [META_DIR, "done"] and parts[2][:6].isdigit():
            k = int(parts[2][:6])
        if k is not None and k < n_chunks:
            drop_marker(store, k)                   # the chunk is recomputed
            done.append(f"{META_DIR}/done/{k:06d}.json")
        elif p.is_file() and rel not in skeleton and (k is not None or not rel.startswith(META_DIR + "/")):
            p.unlink()                              # not part of the store (a chunk outside the grid, ...)
            done.append(rel)
    return sorted(set(done))


def store_bytes(path) -> int:
    tot = 0
    for root, _, files in os.walk(path):
        for f in files:
            with contextlib.suppress(OSError):
                tot += os.path.getsize(os.path.join(root, f))
    return tot
