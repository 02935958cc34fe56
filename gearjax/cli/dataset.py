"""CLI command `dataset` (registered on `gearjax.cli.app` on import)."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

import typer

from .app import JsonOpt, echo_json, app

__all__ = ["dataset"]


def _fmt_bytes(n: float) -> str:
    for u in ("B", "KB", "MB", "GB"):
        if n < 1024 or u == "GB":
            return f"{n:.1f} {u}" if u != "B" else f"{int(n)} B"
        n /= 1024
    return f"{n:.1f} GB"


@app.command(name="dataset")
def dataset(spec: Path = typer.Option(..., "--spec", help="Dataset spec (TOML)."),
            out: Path = typer.Option(..., "--out", help="Output zarr store (STORE.zarr)."),
            chunk_size: Optional[int] = typer.Option(None, "--chunk-size",
                                                     help="Samples per chunk/task (default: from memory)."),
            resume: bool = typer.Option(False, "--resume", help="Finish an interrupted store of the same spec."),
            workers: Optional[int] = typer.Option(None, "--workers", help="Local dask worker processes."),
            scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address (tcp://...)."),
            quiet: bool = typer.Option(False, "--quiet", help="Plain log lines instead of a progress bar."),
            as_json: bool = JsonOpt):
    """Simulate a dataset grid into a zarr store (resumable; one task per chunk)."""
    from .. import datasets as D

    s = D.load_spec(spec)
    if workers is not None and workers < 1:
        raise ValueError(f"--workers = {workers} is outside its valid range [1, inf)")

    def log(line):
        typer.echo(line, err=True)

    if quiet:
        summary = D.generate(s, out, chunk_size=chunk_size, resume=resume, workers=workers,
                             scheduler=scheduler, log=log)
    else:
        from rich.console import Console
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                                   TimeRemainingColumn)

        class Rate(TextColumn):
            def __init__(self):
                super().__init__("")

            def render(self, task):
                from rich.text import Text

                el = task.elapsed or 0.0
                new = task.completed - task.fields.get("initial", 0)
                return Text(f"{new / el:.2f} samples/s" if el > 0 and new > 0 else "- samples/s")

        prog = Progress(TextColumn("samples"), BarColumn(), MofNCompleteColumn(), Rate(), TimeElapsedColumn(),
                        TextColumn("ETA"), TimeRemainingColumn(), console=Console(stderr=True), transient=False)
        state = {}

        def progress(done, total):
            if "task" not in state:
                state["task"] = prog.add_task("samples", total=total, completed=done, initial=done)
            else:
                prog.update(state["task"], completed=done)

        with prog:
            summary = D.generate(s, out, chunk_size=chunk_size, resume=resume, workers=workers,
                                 scheduler=scheduler, progress=progress)
    if as_json:
        echo_json(summary)
        return
    typer.echo(f"{summary['store']}: {summary['samples']} samples ({summary['samples_resumed']} resumed, "
               f"{summary['samples_written_now']} new), {summary['invalid']} invalid, "
               f"{summary['samples_per_s']:.2f} samples/s, {summary['wall_s']:.1f} s, "
               f"{_fmt_bytes(summary['store_bytes'])}" + ("" if summary["complete"] else " [INCOMPLETE]"))
