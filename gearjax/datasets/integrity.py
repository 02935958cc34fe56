"""Store integrity: `verify` checks a store's files against its manifest and every chunk,
and repairs what the spec can recompute (docs/datasets.md)."""
import os
from pathlib import Path
from typing import Callable, Optional

from . import runner as _runner
from . import store as _store
from .spec import DatasetSpec
from .store import store_info

__all__ = ["verify"]


def verify(store, repair: bool = False, workers: Optional[int] = None, scheduler: Optional[str] = None,
           progress: Optional[Callable] = None, log: Optional[Callable] = None) -> dict:
    """Check `store`: every file against its manifest (metadata, labels, coordinates,
    signals, markers, root attributes), every chunk deeply (marker, sizes, decoding,
    shape, checksums, NaN exactly where not valid), and that it is complete. Returns a
    report with one entry per chunk, `problems` (one line each) and `complete` (True
    only for a finished store with nothing wrong); writes nothing.

    repair: first refuse (ValueError naming it) what cannot be recomputed, before
    writing anything; then rewrite the metadata, labels and coordinates from the spec,
    recompute the chunks that fail, were never written or whose files or marker differ
    from the manifest, and finish the store (`files_restored`, `repaired`)."""
    store = Path(store)
    pre = _store.check_store(store, "--verify")
    if not repair or pre["complete"]:
        return pre
    _runner._check_parallel(workers, scheduler)
    if not os.access(store, os.W_OK):
        raise ValueError(f"--verify {store}: store is not writable (needed by --repair)")
    refusal = _store.repair_refusal(store, pre)
    if refusal:
        raise ValueError(f"--verify {store} --repair: {refusal}")
    with _store.locked(store, "--verify"):
        restored = _store.restore_from_spec(store, pre)
        rep = _runner.verify(store, repair=True, workers=workers, scheduler=scheduler, progress=progress, log=log)
        if not _store.is_complete(store) and set(rep["failed"]) | set(rep["missing"]) <= set(rep["repaired"]):
            info = store_info(store)
            _store.finalize(store, DatasetSpec.from_dict(info["spec"]), _store.markers(store))
    post = _store.check_store(store, "--verify")
    rows = [dict(r, repaired=r["chunk"] in rep["repaired"]) for r in pre["per_chunk"]]
    return {**pre, "repaired": rep["repaired"], "files_restored": restored, "complete": post["complete"],
            "remaining": post["problems"] + [f"chunk {r['chunk']}: {r['problem']}" for r in post["per_chunk"]
                                             if r["status"] != "ok"], "per_chunk": rows}
