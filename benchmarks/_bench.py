"""Shared helpers of the benchmark scripts: timing with compile separated, JSON + table."""
from __future__ import annotations

import json
import os
import platform
import statistics
import time

import jax


def block(x):
    return jax.tree_util.tree_map(lambda a: a.block_until_ready() if hasattr(a, "block_until_ready") else a, x)


def timed(fn, *args, repeats: int = 3):
    """(first-call seconds = compile + run, median steady-state seconds, result)."""
    t0 = time.perf_counter()
    out = block(fn(*args))
    first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = block(fn(*args))
        runs.append(time.perf_counter() - t0)
    return first, statistics.median(runs), out


def machine() -> dict:
    return {"cpu_count": os.cpu_count(), "platform": platform.platform(),
            "jax": jax.__version__, "devices": [str(d) for d in jax.devices()]}


def report(name: str, rows: list[dict], extra: dict | None = None) -> None:
    """Print a JSON document and a plain table of the rows."""
    doc = {"benchmark": name, "machine": machine(), "rows": rows, **(extra or {})}
    print(json.dumps(doc, indent=2))
    if rows:
        keys = list(rows[0].keys())
        width = {k: max(len(k), *(len(_fmt(r.get(k))) for r in rows)) for k in keys}
        print()
        print("  ".join(k.ljust(width[k]) for k in keys))
        for r in rows:
            print("  ".join(_fmt(r.get(k)).ljust(width[k]) for k in keys))


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def release(procs, word: str = "go") -> None:
    """Send `word` to every child's stdin at once (the benches' release of timed calls)."""
    for p in procs:
        p.stdin.write(word + "\n")
        p.stdin.flush()


def close_children(procs) -> None:
    """Close the children's stdin (their loop's end) and wait for them."""
    for p in procs:
        try:
            p.stdin.close()
        except OSError:
            pass
        p.wait()
