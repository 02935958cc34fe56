"""Command-line interface: `gearjax COMMAND ...` (also `python -m gearjax`).

Every command takes `--json` for machine-readable output and accepts every preset.
Bad input prints one line naming the parameter and its valid range, and exits with
status 2. Commands live one per module (`info`, `gms`, `errors`, `simulate`, `dataset`,
`analyze`, `calibrate`, `demo`) and register themselves on `app` when imported.
"""
from __future__ import annotations

import dataclasses
import functools
import inspect
import json
import sys
from typing import Optional

import typer

try:  # typer >= 0.20 vendors click as typer._click
    from typer._click import exceptions as _cexc
except ImportError:  # pragma: no cover
    from click import exceptions as _cexc

__all__ = ["app", "main", "CLIError", "echo_json", "GeometryOverrides", "with_geometry_options"]

# rich_markup_mode=None: help text is plain, so bracketed units such as [rps] are kept.
app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  rich_markup_mode=None, help="gearjax: differentiable helical-gear vibration simulator.")


def _version(value: bool):
    if value:
        from .. import __version__

        typer.echo(f"gearjax {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")):
    """gearjax: differentiable helical-gear vibration simulator."""


COMMAND_MODULES = ("info", "gms", "errors", "simulate", "dataset", "analyze", "calibrate", "demo", "learn")


class CLIError(Exception):
    """Bad input reported as one line, exit 2."""


def echo_json(obj) -> None:
    typer.echo(json.dumps(obj, indent=2, default=float))


# ---------------------------------------------------------------- shared options
PresetOpt = typer.Option("khk", "--preset", help="Preset name (khk, bgu_spur_17_38, ross_62_62, phm09_helical).")
StageOpt = typer.Option(0, "--stage", help="Stage of a multi-stage preset that geometry options act on.")
JsonOpt = typer.Option(False, "--json", help="Print JSON.")


@dataclasses.dataclass(frozen=True)
class GeometryOverrides:
    """Geometry options shared by every command that builds a gear pair (None = preset's)."""

    module_mm: Optional[float] = None
    teeth_pinion: Optional[int] = None
    teeth_gear: Optional[int] = None
    face_width_mm: Optional[float] = None
    helix_angle_deg: Optional[float] = None
    pressure_angle_deg: Optional[float] = None
    bore_radius_mm: Optional[float] = None
    tip_relief: Optional[bool] = None
    crowning_um: Optional[float] = None

    def fields(self) -> dict:
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


_GEOMETRY_OPTIONS = (
    ("module_mm", Optional[float], "--module-mm", "Normal module [mm]."),
    ("teeth_pinion", Optional[int], "--teeth-pinion", "Pinion teeth."),
    ("teeth_gear", Optional[int], "--teeth-gear", "Gear teeth."),
    ("face_width_mm", Optional[float], "--face-width-mm", "Face width [mm]."),
    ("helix_angle_deg", Optional[float], "--helix-angle-deg", "Helix angle [deg]."),
    ("pressure_angle_deg", Optional[float], "--pressure-angle-deg", "Normal pressure angle [deg]."),
    ("bore_radius_mm", Optional[float], "--bore-radius-mm", "Bore radius [mm]."),
    ("tip_relief", Optional[bool], "--tip-relief/--no-tip-relief", "Parabolic tip relief on/off."),
    ("crowning_um", Optional[float], "--crowning-um", "Parabolic lead crowning at each face end [um]."),
)


def with_geometry_options(fn):
    """Add the geometry options to a command; the command receives `geometry=GeometryOverrides`."""
    sig = inspect.signature(fn)
    kept = [p for p in sig.parameters.values() if p.name != "geometry"]
    extra = [inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, annotation=ann,
                               default=typer.Option(None, flag, help=text))
             for name, ann, flag, text in _GEOMETRY_OPTIONS]
    names = [e[0] for e in _GEOMETRY_OPTIONS]

    @functools.wraps(fn)
    def command(**kw):
        geometry = GeometryOverrides(**{k: kw.pop(k) for k in names})
        return fn(geometry=geometry, **kw)

    command.__signature__ = sig.replace(parameters=[p.replace(kind=inspect.Parameter.KEYWORD_ONLY)
                                                    for p in kept] + extra)
    return command


def register_commands() -> None:
    """Import the command modules (each registers its commands on `app`)."""
    import importlib

    for mod in COMMAND_MODULES:
        importlib.import_module(f"gearjax.cli.{mod}")


def main(argv=None) -> int:
    """Entry point; returns the exit status (2 on bad input, one line on stderr)."""
    register_commands()
    try:
        rc = app(args=argv, standalone_mode=False)    # click returns typer.Exit(n)'s code here
        if isinstance(rc, int) and rc != 0:
            return rc
    except typer.Exit as e:
        return e.exit_code
    except typer.Abort:
        typer.echo("aborted", err=True)
        return 1
    except SystemExit as e:
        return int(e.code or 0) if not isinstance(e.code, str) else 1
    except (_cexc.UsageError, _cexc.ClickException) as e:
        if isinstance(e, _cexc.NoArgsIsHelpError):
            return 0
        msg = e.format_message().replace("\n", " ")
        typer.echo(f"error: {msg}", err=True)
        return 2
    except (ValueError, CLIError, FileNotFoundError) as e:
        typer.echo(f"error: {str(e).splitlines()[0] if str(e) else type(e).__name__}", err=True)
        return 2
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
