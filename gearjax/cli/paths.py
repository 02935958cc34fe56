"""The one check of every command's output paths, before any work.

Every output is refused (ValueError, one line naming the option) when it is one of the
command's inputs or another of its outputs (the same resolved path, or, where both exist,
the same file by inode: `os.path.samefile`, so hard and symbolic links are caught too), when
it lies inside an input folder (a store), when it cannot be written (its folder is missing
or not writable, or it is a directory), and when its suffix is not the format written
(`--out x.txt` for an .npz): a wrong suffix is refused, not corrected, so a file's name
always tells its format.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable, Optional, Tuple

from .._io import check_output_path, temporary_name

__all__ = ["check_outputs", "FORMATS"]

# format -> (suffixes accepted, what the message calls it); "figure": matplotlib's formats
FORMATS = {"npz": ((".npz",), "an .npz"), "csv": ((".csv",), "a CSV (.csv)"), "json": ((".json",), "a JSON (.json)")}


def _figure_suffixes() -> tuple:
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(sorted("." + k for k in FigureCanvasBase.get_supported_filetypes()))


def _real(p: Path) -> str:
    return os.path.realpath(os.path.abspath(p))


def _same(a: Path, b: Path) -> bool:
    if _real(a) == _real(b):
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def _inside(p: Path, folder: Path) -> bool:
    if not folder.is_dir():
        return False
    real, top = _real(p), _real(folder)
    return real.startswith(top.rstrip(os.sep) + os.sep)


def _probe(option: str, path: Path, folder: Path) -> None:
    """Create and remove a hidden file in folder: the one test that holds for every user
    (root included) and file system (/proc, read-only mounts)."""
    probe = temporary_name(folder / (path.name or "probe"))
    try:
        os.close(os.open(probe, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
    except OSError as e:
        raise ValueError(f"{option} {path}: cannot write in folder {folder} ({e.strerror or type(e).__name__})") \
            from None
    try:
        os.unlink(probe)
    except OSError:
        pass


def _check_dir(option: str, path: Path) -> None:
    """A folder the command creates (with its parents) or writes into."""
    if path.exists():
        if not path.is_dir():
            raise ValueError(f"--out {path}: exists and is not a directory" if option == "--out"
                             else f"{option} {path}: exists and is not a directory")
        _probe(option, path, path)
        return
    top = Path(os.path.abspath(path)).parent
    while not top.exists():
        top = top.parent
    if not top.is_dir():
        raise ValueError(f"{option} {path}: cannot be created ({top} is not a folder)")
    _probe(option, path, top)


def check_outputs(outputs: Iterable[Tuple[str, Optional[os.PathLike], str]],
                  inputs: Iterable[Tuple[str, Optional[os.PathLike]]] = ()) -> None:
    """Refuse bad output paths before any work (module doc). outputs: (option, path,
    format) with format "npz", "csv", "json", "figure", "dir" (a folder the command fills)
    or "store" (a dataset store: only the identity checks here, the store's own checks
    are the dataset module's); inputs: (option, path). None paths are skipped."""
    outs = [(o, Path(p), f) for o, p, f in outputs if p is not None]
    ins = [(o, Path(p)) for o, p in inputs if p is not None]
    for i, (opt, path, _) in enumerate(outs):
        for iopt, ipath in ins:
            if _same(path, ipath):
                raise ValueError(f"{opt} {path} is also {iopt} (an input): writing it would destroy the input; "
                                 f"give another file name")
            if _inside(path, ipath):
                raise ValueError(f"{opt} {path} lies inside {iopt} {ipath} (an input); give a path outside it")
        for opt2, path2, _ in outs[:i]:
            if _same(path, path2):
                raise ValueError(f"{opt} {path} is also {opt2}: each output needs its own file name")
    for opt, path, fmt in outs:
        if fmt == "store":
            continue
        if fmt == "dir":
            _check_dir(opt, path)
            continue
        check_output_path(path, opt)
        _probe(opt, path, path.parent if str(path.parent) else Path("."))
        if fmt == "figure":
            ok, what = _figure_suffixes(), "a figure"
        else:
            ok, what = FORMATS[fmt]
        if path.suffix.lower() not in ok:
            shown = ", ".join(ok) if len(ok) <= 4 else ", ".join(s for s in (".png", ".pdf", ".svg") if s in ok) \
                + " or another of matplotlib's formats"
            raise ValueError(f"{opt} {path}: the file written is {what}; give a name ending in {shown}"
                             + (f" (not {path.suffix})" if path.suffix else ""))
