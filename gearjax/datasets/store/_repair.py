"""A whole store against its manifest and its spec: `check_store` (every file and every
chunk), `repair_refusal` and `restore_from_spec` (what `--repair` rewrites from the spec), and
`finalize` (a store whose every chunk is recorded, completed).
"""
from __future__ import annotations

import functools
import json
import os
import tempfile
from pathlib import Path
from typing import Optional

from ..._io import temporary_name, write_json
from ..spec import DatasetSpec
from ._layout import (MANIFEST, META_DIR, _COORDS, _DATA, _LABELS, _meta, _write_skeleton, chunk_bounds,
                      mark_incomplete, store_info)
from ._manifest import _files, _findings, _is_data_chunk, _what, unreadable_array, write_manifest
from ._markers import StoreView, _file_sha, drop_marker, markers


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
