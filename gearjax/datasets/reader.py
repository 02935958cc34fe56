"""Reading a dataset store: `open_dataset` (xarray) and `iter_batches` (numpy batches).

Neither hands out a sample whose chunk is missing or torn, nor a label or coordinate
that differs from what the store completed with: `open_dataset` refuses an incomplete
store, compares every metadata, label and coordinate file and the store's records with
the manifest (SHA-256), and checks every chunk's marker and encoded file sizes
(`gearjax.datasets.store`); `iter_batches` also compares each chunk's decoded data
with its SHA-256 checksums the first time it reads it. Both raise ValueError naming the
array and chunk (never a codec's error); `gearjax dataset --verify STORE --repair`
recomputes it. xarray's zarr reader:
https://docs.xarray.dev/en/stable/generated/xarray.open_zarr.html.
"""
from __future__ import annotations

import collections
import functools
from pathlib import Path
from typing import Iterator

import numpy as np

from .. import _checks
from . import store as S

__all__ = ["open_dataset", "iter_batches"]

_LABELS = ("sample", "preset", "grade", "speed_rps", "load_nm", "draw", "seed", "valid")
_CACHE_BYTES = 256 << 20          # decoded chunks kept by iter_batches


def _refuse(path: Path, what: str):
    return ValueError(f"{path}: {what}; run `gearjax dataset --verify {path} --repair`")


def _unreadable(path: Path, e: Exception) -> ValueError:
    """A zarr / codec error in words: the array and chunk that fail (`store.unreadable_array`)."""
    where = S.unreadable_array(path) or f"unreadable ({type(e).__name__}: {e})"
    return _refuse(path, where)


def open_dataset(path, allow_incomplete: bool = False):
    """The store as a lazy (dask-backed) xarray.Dataset. Raises ValueError if `path` is
    not a gearjax store, is incomplete, has a metadata, label or coordinate file that
    differs from its manifest, or a chunk whose marker is missing or whose files differ
    from it (naming the array and chunk). allow_incomplete: skip these checks (for
    inspecting a store being written: unfinished chunks read as NaN with valid False;
    an undecodable index coordinate still raises ValueError naming it)."""
    import xarray as xr

    path = Path(path)
    if S.store_info(path) is None:
        raise ValueError(f"{path}: not a gearjax dataset store")
    incomplete = ValueError(f"{path}: store is incomplete (interrupted?); finish it with `gearjax dataset --resume`")
    if not allow_incomplete:
        if not S.is_complete(path):
            raise incomplete
        problems = S.manifest_problems(path, reading=True)
        if problems:
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            if problems[0].startswith("store identity"):        # the one thing --repair cannot recompute
                raise ValueError(f"{path}: {problems[0]}{more}; it cannot be repaired: rebuild the store")
            raise _refuse(path, problems[0] + more)
    try:
        with S.quiet():
            ds = xr.open_zarr(path)
    except Exception as e:                  # noqa: BLE001 (a codec's or zarr's error on an index coordinate)
        raise _unreadable(path, e) from None
    if allow_incomplete:
        return ds
    if ds.attrs.get(S.STATUS_ATTR) != "complete":
        raise incomplete
    view, recs = S.StoreView(path), S.markers(path)
    for k in range(len(view.bounds)):
        problem = view.check(k, recs.get(k), deep=False)
        if problem:
            raise _refuse(path, f"{view.describe(k)}: {problem}")
    return _checked_arrays(ds, path, view, recs)


@functools.lru_cache(maxsize=8)
def _view(path: str, stamp: tuple) -> "S.StoreView":
    """The StoreView of a store, kept while its root zarr.json is unchanged (stamp)."""
    return S.StoreView(path)


def _checked_block(path: str, k: int, rec: dict, flags: bool) -> np.ndarray:
    """Chunk k's decoded signals (or flags) compared with its marker's checksums."""
    st = (Path(path) / "zarr.json").stat()
    view = _view(path, (st.st_mtime_ns, st.st_size, st.st_ino))
    try:
        if flags:
            return view.read_valid_checked(k, rec)
        return view.read_checked(k, rec)[0]
    except ValueError as e:
        raise _refuse(Path(path), str(e)) from None


def _checked_arrays(ds, path: Path, view: "S.StoreView", recs: dict):
    """`signals` and `valid` as dask arrays of one task per chunk that decodes it and
    compares it with its marker's checksums when it is computed (ValueError naming the
    chunk; a codec's error never reaches the user)."""
    import dask
    import dask.array as da

    def blocks(name, flags):
        var = ds[name]
        parts = [da.from_delayed(dask.delayed(_checked_block, pure=True)(str(path), k, recs[k], flags),
                                 shape=(b - a,) + var.shape[1:], dtype=var.dtype)
                 for k, (a, b) in enumerate(view.bounds)]
        return var.copy(data=da.concatenate(parts, axis=0))

    return ds.assign(signals=blocks("signals", False), valid=blocks("valid", True))


class _Chunks:
    """Decoded chunks of a store (a small LRU), checked against their markers once."""

    def __init__(self, path: Path, verify: bool):
        self.path, self.verify = path, verify
        self.view, self.recs = S.StoreView(path), S.markers(path)
        self.cache: collections.OrderedDict = collections.OrderedDict()
        self.checked: set = set()

    def signals(self, k: int) -> np.ndarray:
        if k in self.cache:
            self.cache.move_to_end(k)
            return self.cache[k]
        try:
            if self.verify and k not in self.checked:
                y, _ = self.view.read_checked(k, self.recs[k])
                self.checked.add(k)
            else:
                y, _ = self.view.read(k)
        except ValueError as e:
            raise _refuse(self.path, str(e)) from None
        self.cache[k] = y
        while len(self.cache) > 1 and sum(v.nbytes for v in self.cache.values()) > _CACHE_BYTES:
            self.cache.popitem(last=False)
        return y

    def rows(self, idx: np.ndarray) -> np.ndarray:
        c = self.view.chunk_size
        ks = idx // c
        out = None
        for k in np.unique(ks):
            sel = ks == k
            y = self.signals(int(k))
            if out is None:
                out = np.empty((len(idx),) + y.shape[1:], dtype=y.dtype)
            out[sel] = y[idx[sel] - int(k) * c]
        return out


def str_labels(lab: dict) -> dict:
    """The labels with the string ones (preset, fault_type, fault_wheel) as numpy str arrays
    (the store holds them as objects), as every batch hands them out."""
    return {k: np.asarray([str(x) for x in v]) if k in ("preset", "fault_type", "fault_wheel") else v
            for k, v in lab.items()}


def iter_batches(path, batch_size: int, shuffle: bool = False, seed: int = 0, include_invalid: bool = False,
                 drop_last: bool = False, verify: bool = True) -> Iterator[dict]:
    """Batches of a complete store as dicts of numpy arrays: "signals" (b, channel, time)
    float32 and the labels sample, preset (str), grade, speed_rps, load_nm, draw, seed,
    valid, and those of the spec's optional axes (fault_type, zeta, snr_db, ...). Invalid samples are skipped unless include_invalid. shuffle: permutation from
    numpy's default_rng(seed) (one order per seed). verify: compare each chunk with its
    checksums when first read (ValueError naming a chunk that fails). No torch
    dependency: wrap it in an IterableDataset (see docs/datasets.md)."""
    _checks.integer("batch_size", batch_size, 1, None)
    for name, v in (("shuffle", shuffle), ("include_invalid", include_invalid), ("drop_last", drop_last),
                    ("verify", verify)):
        _checks.flag(name, v)
    path = Path(path)
    ds = open_dataset(path)
    extra = [k for k, c in ds.coords.items() if c.dims == ("sample",) and k not in _LABELS]
    try:
        lab = {k: np.asarray(ds[k].values) for k in _LABELS + tuple(extra)}
    except Exception as e:                  # noqa: BLE001 (changed since open_dataset checked it)
        raise _unreadable(path, e) from None
    lab = str_labels(lab)
    idx = np.arange(len(lab["sample"])) if include_invalid else np.flatnonzero(lab["valid"])
    if shuffle:
        idx = np.random.default_rng(_checks.integer("seed", seed, 0, None)).permutation(idx)
    chunks = _Chunks(path, verify)
    for a in range(0, len(idx), batch_size):
        b = idx[a:a + batch_size]
        if drop_last and len(b) < batch_size:
            break
        yield {"signals": chunks.rows(b), **{k: v[b] for k, v in lab.items()}}
