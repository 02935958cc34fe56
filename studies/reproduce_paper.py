#!/usr/bin/env python
"""Regenerate every figure of the tutorial notebooks as PNG files (docs/notebooks.md; `make reproduce`).

    python studies/reproduce_paper.py [--fast] [--out out/figures] [--only 01 04]

Each notebook in notebooks/ (jupytext percent format) is converted to ipynb in memory
and executed top to bottom by nbclient in a kernel that runs THIS interpreter
(`sys.executable -m ipykernel_launcher`; no kernelspec is registered or looked up), with
GEARJAX_FIG_DIR=<out> (the notebooks save their figures there) and, with --fast,
GEARJAX_FAST=1 (the small CI grids). A JAX persistent compilation cache shared by the
kernels (GEARJAX_JAX_CACHE, default a temporary folder) saves some recompilation
between notebooks. Prints the wall time of each notebook.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = ROOT / "notebooks"


def notebook_paths(only=None) -> list[Path]:
    """The tutorial notebooks (notebooks/NN_*.py), sorted; `only`: NN prefixes to keep."""
    paths = sorted(p for p in NOTEBOOK_DIR.glob("[0-9][0-9]_*.py"))
    if only:
        paths = [p for p in paths if any(p.name.startswith(o) for o in only)]
    return paths


def _kernel_manager():
    """A KernelManager whose kernel is `sys.executable -m ipykernel_launcher` (the venv's)."""
    from jupyter_client.kernelspec import KernelSpec
    from jupyter_client.manager import KernelManager

    spec = KernelSpec(argv=[sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
                      display_name=f"gearjax ({sys.executable})", language="python", name="gearjax-venv")

    class _VenvKernelManager(KernelManager):
        @property
        def kernel_spec(self):
            return spec

    return _VenvKernelManager(kernel_name="gearjax-venv")


def kernel_env(fast: bool, fig_dir=None, cache_dir=None) -> dict:
    """Environment variables the notebooks read (set in the kernel's environment)."""
    env = {"GEARJAX_FAST": "1" if fast else "0", "MPLBACKEND": "module://matplotlib_inline.backend_inline"}
    if fig_dir is not None:
        env["GEARJAX_FIG_DIR"] = str(fig_dir)
    if cache_dir is not None:
        env.update(JAX_COMPILATION_CACHE_DIR=str(cache_dir), JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
                   JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="-1")
    return env


def execute_notebook(path, fast: bool = True, fig_dir=None, cache_dir=None, timeout: int = 1800):
    """Execute one notebook; returns (executed nbformat notebook, wall seconds).

    Raises nbclient.exceptions.CellExecutionError on the first failing cell."""
    import jupytext
    from nbclient import NotebookClient

    nb = jupytext.read(str(path))
    old = {}
    env = kernel_env(fast, fig_dir, cache_dir)
    for k, v in env.items():                  # the kernel inherits this process's environment
        old[k] = os.environ.get(k)
        os.environ[k] = v
    try:
        client = NotebookClient(nb, km=_kernel_manager(), timeout=timeout, allow_errors=False,
                                resources={"metadata": {"path": str(Path(path).parent)}})
        t0 = time.perf_counter()
        # cleanup_kc: shut the kernel down at the end. nbclient keeps a kernel alive when the
        # KernelManager is passed in (owns_km is False), and the suite's kernels (0.3-1.3 GB each)
        # then stayed alive until pytest exited: with three workers' 5-7 GB the OOM killer took a
        # worker at 93-97 % of `make test-all` (dmesg, 2026-12-25).
        client.execute(cleanup_kc=True)
        return nb, time.perf_counter() - t0
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def notebook_text(nb) -> str:
    """All stream / text outputs of an executed notebook, concatenated."""
    out = []
    for cell in nb.cells:
        for o in cell.get("outputs", []):
            if o.get("output_type") == "stream":
                out.append(o.get("text", ""))
            elif "data" in o and "text/plain" in o["data"]:
                out.append(o["data"]["text/plain"])
    return "".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fast", action="store_true", help="small grids and short signals (GEARJAX_FAST=1)")
    ap.add_argument("--out", default="out/figures", help="folder for the PNG figures (default out/figures)")
    ap.add_argument("--only", nargs="*", help="notebook number prefixes to run, e.g. 01 04")
    ap.add_argument("--save-notebooks", metavar="DIR", help="also write the executed .ipynb files there")
    args = ap.parse_args(argv)
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    cache = os.environ.get("GEARJAX_JAX_CACHE") or tempfile.mkdtemp(prefix="gearjax_jax_cache_")
    paths = notebook_paths(args.only)
    if not paths:
        print("no notebooks selected", file=sys.stderr)
        return 2
    total = 0.0
    failed = []
    for p in paths:
        try:
            nb, dt = execute_notebook(p, fast=args.fast, fig_dir=out, cache_dir=cache)
        except Exception as e:              # report and go on with the next notebook
            print(f"{p.name}: FAILED: {str(e)[-2000:]}", file=sys.stderr)
            failed.append(p.name)
            continue
        total += dt
        print(f"{p.name}: {dt:.1f} s", flush=True)
        if args.save_notebooks:
            import nbformat

            d = Path(args.save_notebooks)
            d.mkdir(parents=True, exist_ok=True)
            nbformat.write(nb, d / (p.stem + ".ipynb"))
    pngs = sorted(out.glob("*.png"))
    print(f"{len(paths) - len(failed)}/{len(paths)} notebooks in {total:.1f} s; {len(pngs)} figures in {out}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
