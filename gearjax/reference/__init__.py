"""gearjax against the group's public spur model (the reference comparisons).

Two comparisons, each a module with a command line (`python -m gearjax.reference bgu|faults
[--json] ...`, `--help` after the name for its options):

- `gearjax.reference.bgu`: every reference case gearjax can express on the `bgu_spur_17_38`
  preset (ideal, DIN7 seeds, the replays of the reference's deviations, 20 um eccentricity,
  the five fault cases): relative errors of the RMS, kurtosis, GMS maximum and error force
  (docs/excitation.md, docs/modulation.md, docs/faults.md);
- `gearjax.reference.faults`: the five fault cases in detail: the faulty GMS over the fault
  period pointwise and its faulted interval, and the vibration (docs/faults.md).

The reference data is not part of the package: it is read from a folder (`ref_dir`, the
command lines' `--ref-dir`), by default the source tree's `tests/data/bgu-spur` (short
copies and summaries) or `../shared/reference/bgu-spur` beside it (the full records).
tests/test_replay.py and tests/test_faults.py assert the numbers.

This package sits above `presets` (it builds its trains from them): nothing in
`gearjax.mesh` or `gearjax.dynamics` imports it.
"""
from . import bgu, faults
from .bgu import Comparison, order_table, table


def compare_bgu(cases=None, ref_dir=None, short: bool = False, draws: int = 10,
                conventions: str = "reference") -> dict:
    """Run the spur-model comparison (`gearjax.reference.bgu`): {"cases": {case: entry},
    "not_expressible", "settings"}; cases None: all of them; ref_dir None: the default
    reference folder (`bgu.default_ref_dir`)."""
    return Comparison(bgu.default_ref_dir() if ref_dir is None else ref_dir, short, draws, conventions).run(cases)


def compare_faults(cases=None, ref_dir=None, short: bool = True, vibration: bool = True, **conventions) -> dict:
    """Run the fault comparison (`gearjax.reference.faults.run`): {case: entry}; conventions:
    fault_lookup ("preset" | "mesh"), breakage_model ("beam" | "slices"), through_contact
    ("bgu" | "kept" | "lost"), the reference's by default."""
    return faults.run(cases, faults.default_ref_dir() if ref_dir is None else ref_dir, short, vib=vibration,
                      **conventions)


__all__ = ["bgu", "faults", "Comparison", "compare_bgu", "compare_faults", "order_table", "table"]
