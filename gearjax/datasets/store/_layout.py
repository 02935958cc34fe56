"""The store's layout: the names of its metadata folder, arrays, coordinates and labels, its
paths and records (`store_info`, `is_complete`, `chunk_bounds`), the full-size dataset the
spec determines (`_write_skeleton`: every `zarr.json`, the labels and coordinates) and the
status attribute the readers check (`mark_incomplete`).
"""
from __future__ import annotations

import contextlib
import json
import os
import warnings
from pathlib import Path
from typing import Iterator, Optional

import numpy as np

import gearjax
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


def _rel(store: Path, p: Path) -> str:
    return Path(p).relative_to(store).as_posix()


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


def store_bytes(path) -> int:
    tot = 0
    for root, _, files in os.walk(path):
        for f in files:
            with contextlib.suppress(OSError):
                tot += os.path.getsize(os.path.join(root, f))
    return tot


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
    from zarr.codecs import ZstdCodec

    n, nch, T = spec.n_samples, len(spec.channels), spec.n_time
    # signals: zstd's fast mode (level -1): a fixed-speed run repeats itself and still packs
    # to 0.18 (zarr's default level: 0.16); random speeds do not pack (1.00 against 0.93), at
    # a fifth of the default's encoding time (docs/datasets.md, "Store layout")
    enc = {"signals": {"chunks": (chunk, nch, T), "compressors": [ZstdCodec(level=-1)]}, "valid": {"chunks": (chunk,)}}
    enc.update({c: {"chunks": (n,)} for c in _LABELS + tuple(k for k in spec.labels([0]) if k not in _LABELS)})
    with quiet():
        _dataset(spec, chunk, version).to_zarr(path, mode="w-", compute=False, zarr_format=3, encoding=enc,
                                               consolidated=True)
    if status:
        _set_status(path, **status)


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
