"""The chunks and their markers: `write_chunk` (a chunk's data by region, then its marker
with the checksums and file sizes), `markers`, `drop_marker`, and `StoreView` (a store's chunks
read and checked against their markers).
"""
from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Optional

import numpy as np

from ..._io import write_json
from ._layout import _done_dir, _read_json, _rel, chunk_bounds, quiet, store_info
from ._lock import _me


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


_WARM: set = set()


def open_for_writes(store) -> None:
    """Import the writers and open the store once per process (zarr starts its I/O loop),
    so that a worker's first `write_chunk` costs what the others do."""
    key = str(Path(store).resolve())
    if key in _WARM:
        return
    import xarray  # noqa: F401
    import zarr

    with quiet():
        zarr.open_group(key, mode="r+")
    _WARM.add(key)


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
