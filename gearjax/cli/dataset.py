"""CLI command `dataset` (registered on `gearjax.cli.app` on import).

    gearjax dataset --spec SPEC.toml --out STORE.zarr [--chunk-size N] [--resume]
                    [--workers N | --scheduler ADDR] [--quiet] [--json]
    gearjax dataset --verify STORE.zarr [--repair [--workers N | --scheduler ADDR]] [--quiet] [--json]

`--resume` checks every recorded chunk first and recomputes those that fail; `--verify`
only reports (every file against the store's manifest, every chunk; exit status 1 naming
what is wrong), `--verify --repair` rewrites the metadata, labels and coordinates and
recomputes the chunks with the store's own spec. See docs/datasets.md.
"""
from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Iterator, Optional

import typer

from .app import JsonOpt, app, echo_json
from .paths import check_outputs

__all__ = ["dataset"]


def _fmt_bytes(n: float) -> str:
    for u in ("B", "KB", "MB", "GB"):
        if n < 1024 or u == "GB":
            return f"{n:.1f} {u}" if u != "B" else f"{int(n)} B"
        n /= 1024
    return f"{n:.1f} GB"


def _log(line: str) -> None:
    typer.echo(line, err=True)


@contextlib.contextmanager
def _reporting(quiet: bool) -> Iterator[dict]:
    """Callbacks for the runner: plain log lines (quiet) or a rich progress bar."""
    if quiet:
        yield {"log": _log}
        return
    from rich.console import Console
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)
    from rich.text import Text

    class Rate(TextColumn):
        def __init__(self):
            super().__init__("")

        def render(self, task):
            el = task.elapsed or 0.0
            new = task.completed - task.fields.get("initial", 0)
            return Text(f"{new / el:.2f} samples/s" if el > 0 and new > 0 else "- samples/s")

    prog = Progress(TextColumn("samples"), BarColumn(), MofNCompleteColumn(), Rate(), TimeElapsedColumn(),
                    TextColumn("ETA"), TimeRemainingColumn(), console=Console(stderr=True), transient=False)
    state = {}

    def progress(done, total):             # the bar starts with the work: a refusal prints one line
        if "task" not in state:
            prog.start()
            state["task"] = prog.add_task("samples", total=total, completed=done, initial=done)
        else:
            prog.update(state["task"], completed=done)

    try:
        yield {"progress": progress, "log": prog.console.print}
    finally:
        if "task" in state:
            prog.stop()


def _check_modes(spec, out, chunk_size, resume, verify, repair, workers, scheduler) -> None:
    """One line for a wrong combination of options (before anything is read)."""
    if verify is not None:
        extra = [f for f, v in (("--spec", spec), ("--out", out), ("--chunk-size", chunk_size),
                                ("--resume", resume)) if v]
        if extra:
            raise ValueError(f"--verify {verify}: {', '.join(extra)} cannot be combined with --verify "
                             f"(the store holds its spec and chunk size)")
        if (workers or scheduler) and not repair:
            raise ValueError("--workers/--scheduler apply to --verify only with --repair")
        return
    if repair:
        raise ValueError("--repair needs --verify STORE (--resume repairs while finishing a store)")
    if spec is None or out is None:
        raise ValueError(f"{'--spec' if spec is None else '--out'} is required (or --verify STORE)")


@app.command(name="dataset")
def dataset(spec: Optional[Path] = typer.Option(None, "--spec", help="Dataset spec (TOML)."),
            out: Optional[Path] = typer.Option(None, "--out", help="Output zarr store (STORE.zarr)."),
            chunk_size: Optional[int] = typer.Option(None, "--chunk-size",
                                                     help="Samples per chunk/task (default: from memory)."),
            resume: bool = typer.Option(False, "--resume",
                                        help="Finish a store of the same spec; recorded chunks are checked "
                                             "and those that fail are recomputed."),
            verify: Optional[Path] = typer.Option(None, "--verify",
                                                  help="Check every file of STORE against its manifest and every "
                                                       "chunk (readable, checksum, shape, finite where valid); "
                                                       "exit 1 naming what is wrong."),
            repair: bool = typer.Option(False, "--repair", help="With --verify: recompute what fails."),
            workers: Optional[int] = typer.Option(None, "--workers", help="Local dask worker processes."),
            scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address (tcp://...)."),
            quiet: bool = typer.Option(False, "--quiet", help="Plain log lines instead of a progress bar."),
            as_json: bool = JsonOpt):
    """Simulate a dataset grid into a zarr store (resumable; one task per chunk), or check one."""
    from .. import datasets as D

    _check_modes(spec, out, chunk_size, resume, verify, repair, workers, scheduler)
    check_outputs([("--out", out, "store")], [("--spec", spec)])
    if verify is not None:
        with _reporting(quiet) if repair else contextlib.nullcontext({}) as cb:
            report = D.verify(verify, repair=repair, workers=workers, scheduler=scheduler, **cb)
        _print_verify(report, as_json)
        if not (report["complete"] and set(report["failed"]) <= set(report["repaired"])):
            raise typer.Exit(1)
        return
    s = D.load_spec(spec)
    with _reporting(quiet) as cb:
        summary = D.generate(s, out, chunk_size=chunk_size, resume=resume, workers=workers,
                             scheduler=scheduler, **cb)
    if as_json:
        echo_json(summary)
        return
    rate = summary["kept_draw_seconds_per_s"]
    typer.echo(f"{summary['store']}: {summary['samples']} samples ({summary['samples_resumed']} resumed, "
               f"{summary['samples_written_now']} new"
               + (f", chunks {summary['chunks_recomputed']} recomputed" if summary["chunks_recomputed"] else "")
               + f"), {summary['invalid']} invalid, {summary['wall_s']:.1f} s"
               + (f", {rate:.3g} s of signal per s (compile excluded)" if rate else "")
               + f", {_fmt_bytes(summary['store_bytes'])}" + ("" if summary["complete"] else " [INCOMPLETE]"))


def _print_verify(report: dict, as_json: bool) -> None:
    if as_json:
        echo_json(report)
        return
    for row in report["per_chunk"]:
        if row["status"] != "ok":
            typer.echo(f"chunk {row['chunk']} (samples {row['start']}-{row['stop'] - 1}): {row['status']}: "
                       f"{row['problem']}" + (" [recomputed]" if row["repaired"] else ""))
    for line in report.get("problems", []):
        typer.echo(line)
    for line in report.get("remaining", []):
        typer.echo(f"still wrong after the repair: {line}")
    typer.echo(f"{report['store']}: {report['chunks']} chunks, {report['ok']} ok, {len(report['failed'])} failed, "
               f"{len(report['missing'])} missing" +
               (f", {len(report['repaired'])} recomputed" if report["repaired"] else "") +
               ("; complete" if report["complete"] else "; INCOMPLETE"))
