"""The dataset store (moved to the package's private modules)."""
from ._layout import (MANIFEST, META_DIR, STATUS_ATTR, StoreView, check_store, chunk_bounds, chunk_files,
                      create_store, drop_marker, finalize, is_complete, is_scratch, locked, manifest_problems,
                      mark_incomplete, markers, quiet, remove_dead_leftovers, repair_refusal, restore_from_spec,
                      store_bytes, store_info, unreadable_array, write_chunk, write_manifest)
from ._layout import _publish, write_json  # noqa: F401 (tests read them here)

__all__ = ["META_DIR", "STATUS_ATTR", "store_info", "create_store", "chunk_bounds", "write_chunk", "markers",
           "drop_marker", "StoreView", "chunk_files", "finalize", "mark_incomplete", "locked",
           "remove_dead_leftovers", "store_bytes", "is_complete", "MANIFEST", "is_scratch", "write_manifest",
           "manifest_problems", "unreadable_array", "check_store", "repair_refusal", "restore_from_spec"]
