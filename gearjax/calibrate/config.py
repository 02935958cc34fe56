"""`CalibrationConfig`: the numerics and assumptions of a calibration (validated)."""
from __future__ import annotations

import dataclasses
from typing import Optional, Union

from .. import _checks
from ..random import check_seed
from .parameters import check_free

__all__ = ["CalibrationConfig", "METHODS", "DAMPING_FRAMES", "GEOMETRY_FIELDS", "train_for", "check_geometry"]

METHODS = ("adam", "lbfgs", "profile")
DAMPING_FRAMES = ("elastic", "absolute")
# Geometry a calibration may set, with the range each is checked against here (the
# GearPairConfig checks the rest when it is built). A key applies to every stage of the
# train; "<field>@<j>" to stage j only (e.g. "face_width_mm@1"), after the plain key.
GEOMETRY_FIELDS = {"module_mm": (0.2, 50.0), "helix_angle_deg": (0.0, 45.0), "face_width_mm": (1.0, 1000.0),
                   "pressure_angle_deg": (10.0, 30.0)}


def check_geometry(geometry: Optional[dict]) -> dict:
    """The geometry overrides as {field: float} (ValueError naming an unknown field or a value
    outside its range)."""
    out = {}
    for k, v in dict(geometry or {}).items():
        field, _, stage = str(k).partition("@")
        if field not in GEOMETRY_FIELDS or (stage and not stage.isdigit()):
            raise ValueError(f"geometry: {k!r} is not one of: {', '.join(GEOMETRY_FIELDS)} "
                             f"(or <field>@<stage index>)")
        lo, hi = GEOMETRY_FIELDS[field]
        out[k] = _checks.number(f"geometry[{k}]", v, lo, hi)
    return out


def _stage_overrides(geometry: dict, j: int) -> dict:
    """The overrides of stage j: the plain keys, then those of "<field>@j"."""
    out = {k: v for k, v in geometry.items() if "@" not in k}
    out.update({k.partition("@")[0]: v for k, v in geometry.items() if k.partition("@")[2] == str(j)})
    return out


def train_for(preset: str, damping_frame: Optional[str] = None, geometry: Optional[dict] = None):
    """The preset's `TrainConfig`, with its rig's damping frame replaced unless None
    (`gearjax.dynamics.train.RigConfig.damping_frame`) and the geometry overrides applied
    to every stage (PHM09's two stages, 16:48 and 24:40, have the same centre distance
    32 m_n / cos(beta) when they share module and helix angle)."""
    from ..dynamics.train import TrainConfig
    from ..presets import get_preset, get_train

    train = get_train(preset)
    geometry = check_geometry(geometry)
    bad = [k for k in geometry if "@" in k and int(k.partition("@")[2]) >= len(train.stages)]
    if bad:
        raise ValueError(f"geometry: {bad[0]!r} names a stage outside [0, {len(train.stages) - 1}] "
                         f"(preset {preset} has {len(train.stages)} stage(s))")
    if geometry:
        stages = tuple(dataclasses.replace(st, geometry=get_preset(preset, j, **_stage_overrides(geometry, j)))
                       for j, st in enumerate(train.stages))
        train = TrainConfig(stages=stages, rig=train.rig)
    if damping_frame is None or damping_frame == train.rig.damping_frame:
        return train
    return TrainConfig(stages=train.stages, rig=train.rig.replace(damping_frame=damping_frame))


@dataclasses.dataclass(frozen=True)
class CalibrationConfig:
    """Numerics and assumptions of a calibration (`check()` validates, before any computation).

    preset: train preset; free: parameter groups (`gearjax.calibrate.parameters`);
    channels: None = the preset's default channels present in the table; grade, source:
    the profile-error tolerances (DIN 3962 / ISO 1328 via `ProfileErrorSpec`), scaled by
    the error-scale parameters; damping_frame: what the modal damping acts on,
    "elastic" or "absolute" (None: the preset's rig); fs_hz, duration_s, settle_s,
    max_step_us: the simulator's numerics; solution_method: how the basis is solved,
    "etdrk4" (default; max_step_us is its step) or "modal" (`gearjax.dynamics.methods`:
    reverse-mode gradients only, so the damping VJP runs in reverse mode); draws, seed: the profile-error draws of every point (common random numbers);
    torques: N m per load label (used when the table has no load_nm and torque is not
    free, and as the start of free torques); hold_torques: labels whose torque stays at
    `torques[label]` when torque is free (the response is homogeneous in load and error
    scale with the gains, so one torque must be given); geometry: overrides of the
    preset's geometry on every stage (`GEOMETRY_FIELDS`); start / bounds: per parameter or group name;
    band_hz: optional (lo, hi) band of the RMS [Hz]; orders: input-shaft orders whose
    amplitudes are targets (amp_o<K>), weighted by order_weight (one number, or one per order:
    0 reports an order without fitting it); method: "adam", "lbfgs"
    or "profile"; rms_without_orders: orders (each one of `orders`) whose lines are taken out
    of the RMS, measured and simulated alike (RMS^2 - sum A^2 / 2: a diagnostic for a line
    the model cannot make, e.g. PHM09's stage-2 mesh, docs/calibration.md); learning_rate
    (adam), max_iter, tol (relative loss decrease), patience (iterations without it) of the
    early stopping; progress: a progress bar.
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
    solution_method: str = "etdrk4"
    oversample: int = 1
    draws: int = 2
    seed: int = 0
    damping_groups: int = 1
    torques: Optional[dict] = None
    hold_torques: tuple = ()
    geometry: Optional[dict] = None
    start: Optional[dict] = None
    bounds: Optional[dict] = None
    band_hz: Optional[tuple] = None
    orders: tuple = ()
    order_weight: Union[float, tuple] = 1.0
    rms_without_orders: tuple = ()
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
        from ..dynamics.methods import METHODS as SOLUTION_METHODS

        _checks.choice("solution_method", self.solution_method, tuple(SOLUTION_METHODS))
        if self.solution_method != "etdrk4" and self.max_step_us != 10.0:
            raise ValueError(f"max_step_us = {self.max_step_us:g} is an option of solution_method 'etdrk4', "
                             f"not of {self.solution_method!r}")
        if self.damping_frame is not None:
            _checks.choice("damping_frame", self.damping_frame, DAMPING_FRAMES)
        for name in ("draws", "damping_groups", "max_iter", "patience", "oversample"):
            _checks.integer(name, getattr(self, name), 1, None)
        check_seed(self.seed)
        _checks.number("learning_rate", self.learning_rate, 0.0, None, lo_open=True)
        _checks.number("tol", self.tol, 0.0, None)
        if isinstance(self.order_weight, (tuple, list)):
            _checks.number_list("order_weight", list(self.order_weight), 0.0, None, unique=False)
            if len(self.order_weight) != len(self.orders):
                raise ValueError(f"order_weight has {len(self.order_weight)} entries; give one number or one per "
                                 f"order ({len(self.orders)})")
        else:
            _checks.number("order_weight", self.order_weight, 0.0, None)
        _checks.flag("progress", self.progress)
        if self.orders:
            _checks.number_list("orders", list(self.orders), 0.0, None, lo_open=True)
        missing = [k for k in self.rms_without_orders if k not in self.orders]
        if missing:
            raise ValueError(f"rms_without_orders: order {missing[0]:g} is not one of orders "
                             f"({', '.join(f'{k:g}' for k in self.orders) or 'none'}); its amplitude is needed")
        if self.band_hz is not None:
            band = _checks.number_list("band_hz", list(self.band_hz), 0.0, None, unique=False)
            if len(band) != 2 or not band[0] < band[1]:
                raise ValueError(f"band_hz = {tuple(self.band_hz)} must be (lo, hi) with 0 <= lo < hi [Hz]")
        for name, v in (self.torques or {}).items():
            _checks.number(f"torques[{name}]", v, 0.0, None, unit="N m")
        for lab in self.hold_torques:
            if lab not in (self.torques or {}):
                raise ValueError(f"hold_torques: label {lab!r} has no torque in torques")
        check_geometry(self.geometry)
        return self
