"""Atomic file output: write to a temporary in the same folder, then rename.

A reader never sees a half-written file, and a failed write leaves nothing behind
(the temporary is removed on every failure path). `check_output_path` tests that an
output can be written before any computation starts.
"""
from __future__ import annotations

import contextlib
import json
import os
import uuid
from pathlib import Path
from typing import Iterator

import numpy as np

__all__ = ["atomic_path", "write_text", "write_json", "write_npz", "write_csv", "save_figure",
           "check_output_path", "temporary_name"]


def temporary_name(path: Path) -> Path:
    """A hidden, unique sibling of path (same folder, so the rename is atomic)."""
    path = Path(path)
    return path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}{path.suffix}")


def check_output_path(path, option: str = "--out") -> Path:
    """Raise ValueError (one line, naming the option) unless path can be written as a file."""
    path = Path(path)
    if path.exists() and path.is_dir():
        raise ValueError(f"{option} {path}: is a directory; give a file name")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"{option} {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {path}: folder {parent} is not writable")
    if path.exists() and not os.access(path, os.W_OK):
        raise ValueError(f"{option} {path}: file is not writable")
    return path


@contextlib.contextmanager
def atomic_path(path) -> Iterator[Path]:
    """Yield a temporary path to write; renamed to `path` on success, removed on failure."""
    path = Path(path)
    tmp = temporary_name(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_text(path, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_json(path, obj) -> Path:
    return write_text(path, json.dumps(obj, indent=2, default=float) + "\n")


def write_npz(path, **arrays) -> Path:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:            # a file object: numpy adds no ".npz" suffix
            np.savez(fh, **arrays)
    return Path(path)


def write_csv(path, header: str, data, fmt: str = "%.10g") -> Path:
    with atomic_path(path) as tmp:
        np.savetxt(tmp, np.asarray(data), delimiter=",", header=header, comments="", fmt=fmt)
    return Path(path)


def save_figure(fig, path, dpi: int = 120) -> Path:
    """Save a matplotlib Figure atomically (format from the path's suffix)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=(path.suffix.lstrip(".") or "png"))
    return path
