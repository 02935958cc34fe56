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

The package's modules, one idea each: `_layout` (the names, paths and records of a store, the
full-size dataset its spec determines, its status), `_lock` (creation, the writer's lock, dead
runs' leftovers), `_markers` (chunk writes, their markers and checksums, `StoreView`),
`_manifest` (the manifest and a store's files compared with it), `_repair` (a whole store
checked, restored from its spec, finalized).
"""
from ..._io import write_json  # noqa: F401 (tests read it here)
from ._layout import (MANIFEST, META_DIR, STATUS_ATTR, chunk_bounds, is_complete, mark_incomplete, quiet, store_bytes,
                      store_info)
from ._lock import _publish, create_store, locked, remove_dead_leftovers  # noqa: F401
from ._manifest import is_scratch, manifest_problems, unreadable_array, write_manifest
from ._markers import StoreView, chunk_files, drop_marker, markers, open_for_writes, write_chunk
from ._repair import check_store, finalize, repair_refusal, restore_from_spec

__all__ = ["META_DIR", "STATUS_ATTR", "store_info", "create_store", "chunk_bounds", "write_chunk", "open_for_writes", "markers",
           "drop_marker", "StoreView", "chunk_files", "finalize", "mark_incomplete", "locked",
           "remove_dead_leftovers", "store_bytes", "is_complete", "MANIFEST", "is_scratch", "write_manifest",
           "manifest_problems", "unreadable_array", "check_store", "repair_refusal", "restore_from_spec"]
