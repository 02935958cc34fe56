"""`SimResult`: the signals of a host-side simulation (numpy), with their metadata."""
from __future__ import annotations

import dataclasses
import json

import numpy as np

__all__ = ["SimResult"]


@dataclasses.dataclass(frozen=True)
class SimResult:
    """Signals of a simulation: t (T,) [s] and channels name -> (draws, T) arrays."""

    t: np.ndarray
    channels: dict
    fs_hz: float
    speed_rps: float
    load_nm: float
    meta: dict

    def rms(self) -> dict:
        """RMS (mean removed) per channel [channel unit], averaged over draws."""
        return {k: float(np.mean(np.std(v, axis=-1))) for k, v in self.channels.items()}

    def rms_per_draw(self) -> dict:
        return {k: [float(v) for v in np.std(a, axis=-1)] for k, a in self.channels.items()}

    def save(self, path) -> None:
        """Write t, the channels (draws, T) and the metadata (JSON) to an .npz, atomically
        (the format `gearjax analyze` reads)."""
        from .._io import write_npz

        meta = {"speed_rps": self.speed_rps, "load_nm": self.load_nm, "fs_hz": self.fs_hz, **self.meta}
        write_npz(path, t=self.t, meta=json.dumps(meta, default=float), **self.channels)
