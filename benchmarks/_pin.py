"""A benchmark child on one core: pinned, XLA's intra-op threads off. Imports no JAX: call
`pin_to_core` before JAX starts (the flag is read when its backend starts)."""
from __future__ import annotations

import os


def pin_to_core(index: int) -> None:
    """Run this process on core `index` (mod the cores it may use; a no-op where the OS
    has no affinity call) with `--xla_cpu_multi_thread_eigen=false` added to XLA_FLAGS."""
    if hasattr(os, "sched_setaffinity"):
        cores = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cores[index % len(cores)]})
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()
