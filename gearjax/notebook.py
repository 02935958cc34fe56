"""The shared preamble of the tutorial notebooks (notebooks/*.py), public so that they import only public names.

`GEARJAX_FAST=1` selects the small CI version of a notebook; `GEARJAX_FIG_DIR=<dir>`
saves every figure there as PNG (used by `scripts/reproduce_paper.py`);
`GEARJAX_PHM09_DIR` points at the PHM09 records (default: ../shared/data/phm09-helical1
beside the repository).
"""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Optional

__all__ = ["FAST", "FIG_DIR", "save", "phm09_dir", "elapsed"]

FAST = os.environ.get("GEARJAX_FAST", "0") == "1"
FIG_DIR = os.environ.get("GEARJAX_FIG_DIR")
_T0 = time.time()


def save(fig, name: str) -> None:
    """Save a figure as <GEARJAX_FIG_DIR>/<name>.png when that variable is set."""
    if FIG_DIR:
        Path(FIG_DIR).mkdir(parents=True, exist_ok=True)
        fig.savefig(Path(FIG_DIR) / f"{name}.png", dpi=130, bbox_inches="tight")


def phm09_dir() -> Optional[Path]:
    """The folder of the PHM09 helical-1 records, or None when absent."""
    for c in (os.environ.get("GEARJAX_PHM09_DIR"),
              Path(__file__).resolve().parents[2] / "shared" / "data" / "phm09-helical1"):
        if c and any(Path(c).glob("*.zip")):
            return Path(c)
    return None


def elapsed() -> float:
    """Seconds since the notebook imported this module."""
    return time.time() - _T0
