"""Who writes a store: its creation under a temporary name renamed into place
(`create_store`), the writer's lock `.gearjax/lock.json` (`locked`), and the leftovers of dead
runs (creation folders, temporary files) removed before a run starts.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import socket
import uuid
from pathlib import Path
from typing import Iterator, Optional

import gearjax
from ..._io import temporary_name, write_json
from ..spec import DatasetSpec
from ._layout import _done_dir, _meta, _read_json, _write_skeleton, chunk_bounds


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
