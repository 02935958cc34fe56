"""`CalibrationConfig`: the numerics and assumptions of a calibration (validated)."""
from __future__ import annotations

import dataclasses
from typing import Optional

from .. import _checks
from ..random import check_seed
from .parameters import check_free

__all__ = ["CalibrationConfig", "METHODS", "DAMPING_FRAMES", "train_for"]

METHODS = ("adam", "lbfgs", "profile")
DAMPING_FRAMES = ("elastic", "absolute")


def train_for(preset: str, damping_frame: Optional[str] = None):
    """The preset's `TrainConfig`, with its rig's damping frame replaced unless None
    (`gearjax.dynamics.train.RigConfig.damping_frame`)."""
    from ..presets import get_train

    train = get_train(preset)
    if damping_frame is None or damping_frame == train.rig.damping_frame:
        return train
    return get_train(preset, rig=train.rig.replace(damping_frame=damping_frame))


@dataclasses.dataclass(frozen=True)
class CalibrationConfig:
    """Numerics and assumptions of a calibration (`check()` validates, before any computation).

    preset: train preset; free: parameter groups (`gearjax.calibrate.parameters`);
    channels: None = the preset's default channels present in the table; grade, source:
    the profile-error tolerances (DIN 3962 / ISO 1328 via `ProfileErrorSpec`), scaled by
    the error-scale parameters; damping_frame: what the modal damping acts on,
    "elastic" or "absolute" (None: the preset's rig); fs_hz, duration_s, settle_s,
    max_step_us: the simulator's numerics; draws, seed: the profile-error draws of every point (common random numbers);
    torques: N m per load label (used when the table has no load_nm and torque is not
    free, and as the start of free torques); start / bounds: per parameter or group name;
    band_hz: optional (lo, hi) band of the RMS [Hz]; orders: input-shaft orders whose
    amplitudes are targets (amp_o<K>), weighted by order_weight; method: "adam", "lbfgs"
    or "profile"; learning_rate (adam), max_iter, tol (relative loss decrease), patience
    (iterations without it) of the early stopping; progress: a progress bar.
    """

    preset: str = "khk"
    free: tuple = ("damping", "error_scale", "gain")
    channels: Optional[tuple] = None
    grade: int = 7
    source: str = "bgu"
    damping_frame: Optional[str] = None
    fs_hz: float = 40_000.0
    duration_s: float = 0.04
    settle_s: float = 0.04
    max_step_us: float = 10.0
    draws: int = 2
    seed: int = 0
    damping_groups: int = 1
    torques: Optional[dict] = None
    start: Optional[dict] = None
    bounds: Optional[dict] = None
    band_hz: Optional[tuple] = None
    orders: tuple = ()
    order_weight: float = 1.0
    method: str = "adam"
    learning_rate: float = 0.05
    max_iter: int = 300
    tol: float = 1e-9
    patience: int = 10
    progress: bool = True

    def check(self) -> "CalibrationConfig":
        """Validate the fields that the simulator does not (it checks its own numerics)."""
        from ..presets import preset

        preset(self.preset)
        check_free(self.free)
        _checks.choice("method", self.method, METHODS)
        if self.damping_frame is not None:
            _checks.choice("damping_frame", self.damping_frame, DAMPING_FRAMES)
        for name in ("draws", "damping_groups", "max_iter", "patience"):
            _checks.integer(name, getattr(self, name), 1, None)
        check_seed(self.seed)
        _checks.number("learning_rate", self.learning_rate, 0.0, None, lo_open=True)
        _checks.number("tol", self.tol, 0.0, None)
        _checks.number("order_weight", self.order_weight, 0.0, None)
        _checks.flag("progress", self.progress)
        if self.orders:
            _checks.number_list("orders", list(self.orders), 0.0, None, lo_open=True)
        if self.band_hz is not None:
            band = _checks.number_list("band_hz", list(self.band_hz), 0.0, None, unique=False)
            if len(band) != 2 or not band[0] < band[1]:
                raise ValueError(f"band_hz = {tuple(self.band_hz)} must be (lo, hi) with 0 <= lo < hi [Hz]")
        for name, v in (self.torques or {}).items():
            _checks.number(f"torques[{name}]", v, 0.0, None, unit="N m")
        return self
