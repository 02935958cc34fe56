"""The manifest `.gearjax/manifest.json`: the files of a store that matter (`is_scratch`),
`write_manifest`, and a store's files compared with it, in words (`manifest_problems`,
`unreadable_array`).
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Optional

import numpy as np

from ..._io import write_text
from ._layout import MANIFEST, META_DIR, _COORDS, _DATA, _meta, _rel, quiet
from ._markers import StoreView, _file_sha, _size, markers


def is_scratch(rel: str) -> bool:
    """A file that cannot matter (left out of the manifest and its checks): the writer's
    lock `.gearjax/lock.json` (read only by writers, taken over from a dead holder), and
    zarr's `*.partial` files and `gearjax._io` temporaries (`.NAME.tmp-PID-XXXX`) of killed
    writers (never read; the next writer removes them)."""
    name = rel.rsplit("/", 1)[-1]
    return rel == f"{META_DIR}/lock.json" or name.endswith(".partial") or (name.startswith(".") and ".tmp-" in name)


def _files(store: Path) -> dict:
    """rel -> Path of every file of the store that matters, the manifest excepted."""
    out = {}
    for root, dirs, files in os.walk(store):
        dirs.sort()
        for f in sorted(files):
            rel = _rel(store, Path(root) / f)
            if rel != f"{META_DIR}/{MANIFEST}" and not is_scratch(rel):
                out[rel] = Path(root) / f
    return out


def _canonical(obj) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()


def _array_meta(doc) -> dict:
    """shape, chunks, dtype of a zarr.json array document."""
    doc = doc if isinstance(doc, dict) else {}
    grid = doc.get("chunk_grid") if isinstance(doc.get("chunk_grid"), dict) else {}
    return {"shape": doc.get("shape"), "chunks": (grid.get("configuration") or {}).get("chunk_shape"),
            "dtype": doc.get("data_type")}


def _is_data_chunk(rel: str) -> bool:
    parts = rel.split("/")
    return parts[0] in _DATA and len(parts) > 2 and parts[1] == "c"


def write_manifest(store) -> dict:
    """Write `.gearjax/manifest.json` for the store as it is (module doc); the data chunk
    files' SHA-256 are taken from their markers where the sizes agree (the bytes as
    written), the others read. A tool that changes a finished store on purpose (adds an
    array) calls it afterwards. Returns the manifest's content."""
    store = Path(store)
    view, known = StoreView(store), {}
    for k, rec in markers(store).items():
        if 0 <= k < len(view.bounds):
            for name, p in view.files(k).items():
                sha = (rec.get("file_sha256") or {}).get(name)
                if sha and _size(p) == (rec.get("file_bytes") or {}).get(name):
                    known[_rel(store, p)] = sha
    files = {rel: [p.stat().st_size, known.get(rel) or _file_sha(p)] for rel, p in _files(store).items()}
    root = json.loads((store / "zarr.json").read_text())
    meta = (root.get("consolidated_metadata") or {}).get("metadata") or {}
    body = {"format": "gearjax-manifest", "version": 1, "algorithm": "sha256", "files": files,
            "arrays": {n: _array_meta(d) for n, d in meta.items() if d.get("node_type") == "array"},
            "attributes": root.get("attributes", {})}
    write_text(_meta(store) / MANIFEST, _canonical({**body, "self_sha256": hashlib.sha256(_canonical(body)).hexdigest()})
               .decode())
    return body


def _read_manifest(store: Path) -> tuple:
    """(manifest, None), or (None, what is wrong with it)."""
    rel = f"{META_DIR}/{MANIFEST}"
    try:
        doc = json.loads((store / rel).read_bytes())
    except FileNotFoundError:
        return None, f"manifest ({rel}): missing (the store's completion was not recorded, or it was deleted)"
    except (OSError, ValueError) as e:
        return None, f"manifest ({rel}): unreadable ({type(e).__name__})"
    files = doc.get("files") if isinstance(doc, dict) else None
    if not isinstance(files, dict) or not all(isinstance(v, list) and len(v) == 2 for v in files.values()):
        return None, f"manifest ({rel}): not a gearjax manifest"
    body = {k: v for k, v in doc.items() if k != "self_sha256"}
    if hashlib.sha256(_canonical(body)).hexdigest() != doc.get("self_sha256"):
        return None, f"manifest ({rel}): its content differs from its own SHA-256 (damaged)"
    return doc, None


def _kind(name: str) -> str:
    return "array" if name in _DATA else "coordinate" if name in _COORDS else "label"


def _what(rel: str) -> str:
    """A store file in words: 'label grade: chunk 0 (grade/c/0)', 'marker of chunk 1 (...)'."""
    parts = rel.split("/")
    if rel == "zarr.json":
        return "root metadata (zarr.json: attributes, consolidated metadata)"
    if parts[0] == META_DIR:
        if len(parts) == 3 and parts[1] == "done" and parts[2][:6].isdigit():
            return f"marker of chunk {int(parts[2][:6])} ({rel})"
        return {"store.json": f"store identity and spec ({rel})", "complete.json": f"completion record ({rel})",
                MANIFEST: f"manifest ({rel})"}.get(parts[-1], rel)
    name = parts[0]
    if parts[1:] == ["zarr.json"]:
        return f"{_kind(name)} {name}: metadata ({rel})"
    if len(parts) > 2 and parts[1] == "c":
        return f"{_kind(name)} {name}: chunk {','.join(parts[2:])} ({rel})"
    return f"{_kind(name)} {name}: {rel}"


def _detail(path: Path, rel: str, man: dict, size: int) -> str:
    """How a file differs from the manifest (for metadata: which field)."""
    if rel == "zarr.json" or rel.endswith("/zarr.json"):
        try:
            doc = json.loads(path.read_bytes())
        except (OSError, ValueError) as e:
            return f"unreadable ({type(e).__name__})"
        diffs = []
        if rel == "zarr.json":
            have, want = doc.get("attributes") or {}, man.get("attributes") or {}
            diffs += [f"attribute {k} differs from the manifest" for k in sorted(set(have) | set(want))
                      if have.get(k) != want.get(k)]
            meta = ((doc.get("consolidated_metadata") or {}).get("metadata") or {})
            pairs = [(f"consolidated metadata of {n}: ", _array_meta(meta.get(n)), m)
                     for n, m in (man.get("arrays") or {}).items()]
        else:
            pairs = [("", _array_meta(doc), (man.get("arrays") or {}).get(rel.rsplit("/", 1)[0]) or {})]
        for pre, have, want in pairs:
            diffs += [f"{pre}{k} {have.get(k)}, the manifest says {want.get(k)}" for k in ("shape", "chunks", "dtype")
                      if have.get(k) != want.get(k)]
        if diffs:
            return "; ".join(diffs)
    have = path.stat().st_size
    return f"{have} bytes, the manifest says {size}" if have != size else "content differs from the manifest (SHA-256)"


def _findings(store: Path, reading: bool = False, sha=_file_sha) -> list:
    """[(file, problem)] of the store against its manifest (file None: the manifest
    itself). reading: only what the readers check this way (not the data chunks and
    markers, which they check chunk by chunk, nor files the manifest does not list).
    sha: the hash function (`check_store` shares one memo with its chunk checks)."""
    man, problem = _read_manifest(store)
    if man is None:
        return [(f"{META_DIR}/{MANIFEST}", problem)]
    want = man["files"]
    if reading:
        want = {r: v for r, v in want.items() if not _is_data_chunk(r) and not r.startswith(f"{META_DIR}/done/")}
        have = {r: store / r for r in want if (store / r).is_file()}
    else:
        have = _files(store)
    out, gone = [], [r for r in want if r not in have]
    for name in sorted({r.split("/")[0] for r in gone if "/" in r and not r.startswith(META_DIR + "/")}):
        mine = [r for r in want if r.split("/")[0] == name]
        if all(r in gone for r in mine):                   # the whole array
            out += [(r, None) for r in mine[1:]]
            out.append((mine[0], f"{_kind(name)} {name}: deleted (its {len(mine)} files are missing: "
                                 f"{', '.join(mine[:3])}{', ...' if len(mine) > 3 else ''})"))
    named = {r for r, _ in out}
    out += [(r, f"{_what(r)}: missing") for r in gone if r not in named]
    for rel, (size, want_sha) in want.items():
        p = have.get(rel)
        if p is not None and (p.stat().st_size != size or sha(p) != want_sha):
            out.append((rel, f"{_what(rel)}: {_detail(p, rel, man, size)}"))
    if not reading:
        out += [(r, f"{_what(r)}: not in the manifest (not part of the store as it was completed)")
                for r in have if r not in want]
    return out


def manifest_problems(store, reading: bool = False) -> list:
    """One line per file that differs from the manifest (module doc; reading: `_findings`)."""
    return [m for _, m in _findings(Path(store), reading) if m]


def unreadable_array(store) -> Optional[str]:
    """The first metadata file or chunk that zarr cannot read, in words ('coordinate
    time: chunk 0 (time/c/0): unreadable (RuntimeError: ...)'); None if all read. Reads
    the whole store: for error messages."""
    import zarr

    store = Path(store)
    names = sorted(d.name for d in store.iterdir() if d.is_dir() and d.name != META_DIR) if store.is_dir() else []
    for name in names:
        try:
            with quiet():
                arr = zarr.open_array(str(store / name), mode="r")
        except Exception as e:                                 # noqa: BLE001 (any codec / parse error)
            return f"{_what(name + '/zarr.json')}: unreadable ({type(e).__name__}: {e})"
        for idx in np.ndindex(*arr.cdata_shape):
            sel = tuple(slice(i * c, (i + 1) * c) for i, c in zip(idx, arr.chunks))
            try:
                with quiet():
                    arr[sel]
            except Exception as e:                             # noqa: BLE001
                return f"{_what(name + '/' + arr.metadata.encode_chunk_key(idx))}: unreadable ({type(e).__name__}: {e})"
    try:
        with quiet():
            zarr.open_group(str(store), mode="r")
    except Exception as e:                                     # noqa: BLE001
        return f"{_what('zarr.json')}: unreadable ({type(e).__name__}: {e})"
    return None
