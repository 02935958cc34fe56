"""Train configuration: the rig, the stages (gear meshes) and the DOF order.

DOF order (named once, used everywhere). Each wheel contributes six DOF in the order
of paper Eq. 2, [x, y, z, theta, phi, psi] (three translations, rotation about the
shaft axis, tilts about x and y), wheels in the train's order, then the brake
rotation. The single-stage train lists the gear first, then the pinion, so its 13 DOF
are exactly paper Eq. 2:
    x_g, y_g, z_g, theta_g, phi_g, psi_g, x_p, y_p, z_p, theta_p, phi_p, psi_p, theta_b.
"""
from __future__ import annotations

import dataclasses
from typing import Optional

import numpy as np

from .. import _checks

from ..conventions import Conventions
from ..mesh.deviations import DeviationConventions
from ..mesh.geometry import GearPairConfig
from ..mesh.stiffness import GMSOptions

__all__ = ["RigConfig", "Stage", "TrainConfig", "WHEEL_DOFS"]

WHEEL_DOFS = ("x", "y", "z", "theta", "phi", "psi")


def check_zeta(zeta, name: str = "zeta"):
    """A modal damping ratio in [0, 1): a float, or a tuple with one per mode."""
    z = np.atleast_1d(np.asarray(zeta, dtype=float))
    if z.ndim != 1 or not np.all(np.isfinite(z)) or np.any(z < 0) or np.any(z >= 1):
        raise ValueError(f"{name} = {zeta!r} is outside its valid range [0, 1)")
    return float(z[0]) if np.ndim(zeta) == 0 else tuple(float(v) for v in z)


@dataclasses.dataclass(frozen=True)
class RigConfig:
    """Test-rig parameters (SI units unless the name says otherwise).

    Defaults are those of the group's public spur model (arXiv:2410.05073; its values are
    listed in tests/data/bgu-spur/README.md).

    damping: "modal" (ratio `zeta` per mode of the cycle-averaged system) or "rayleigh"
        (alpha M + beta K). damping_frame: what the damping acts on.
        "elastic" (default, physical): the velocity relative to the nominal rigid rotation
        (the motor-driven rotation theta_m(t) r), i.e. the deformation rates only; in
        steady rigid rotation it exerts no force. With Rayleigh stiffness damping this is
        exactly beta times the rate of every spring's deformation (mesh, bearings, shaft
        twists, the input shaft's twist relative to the motor).
        "absolute": the absolute velocities, as the group's spur model does; it then acts
        as a viscous brake proportional to speed (1.8 kN of mean mesh force at 40 rps and
        0 N m on the spur rig), used by the `bgu_spur_17_38` preset to reproduce it.
    """

    bearing_stiffness_n_per_m: float = 1.9e8
    tilt_stiffness_nm_per_rad: float = 1e8
    shaft_radius_mm: float = 10.0
    shaft_length_in_mm: float = 200.0
    shaft_length_out_mm: float = 600.0
    shaft_length_mid_mm: float = 100.0
    brake_inertia_kgm2: float = 4.5e-3
    damping: str = "modal"
    zeta: float | tuple = 0.05
    rayleigh_alpha: float = 0.0
    rayleigh_beta: float = 0.0
    damping_frame: str = "elastic"

    def __post_init__(self):
        for name in ("bearing_stiffness_n_per_m", "tilt_stiffness_nm_per_rad", "shaft_radius_mm",
                     "shaft_length_in_mm", "shaft_length_out_mm", "shaft_length_mid_mm",
                     "brake_inertia_kgm2"):
            object.__setattr__(self, name, _checks.number(name, getattr(self, name), 0.0, None, lo_open=True))
        _checks.choice("damping", self.damping, ("modal", "rayleigh"))
        _checks.choice("damping_frame", self.damping_frame, ("elastic", "absolute"))
        object.__setattr__(self, "zeta", check_zeta(self.zeta))
        for name in ("rayleigh_alpha", "rayleigh_beta"):
            object.__setattr__(self, name, _checks.number(name, getattr(self, name), 0.0, None))

    def replace(self, **kw) -> "RigConfig":
        return dataclasses.replace(self, **kw)


@dataclasses.dataclass(frozen=True)
class Stage:
    """One gear mesh of a train: geometry, GMS options, and the conventions by which its
    profile deviations become the excitation force (physical by default; a preset's
    from `gearjax.presets`, e.g. the group's model's for `bgu_spur_17_38`)."""

    geometry: GearPairConfig
    gms: GMSOptions = GMSOptions()
    deviations: DeviationConventions = DeviationConventions()


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """A gear train: one stage (13 DOF) or two stages (25 DOF), plus the rig.

    conventions: the `gearjax.conventions.Conventions` it was built with (by
    `gearjax.presets.get_train`, its lowered fields read back), None when built by hand.
    A record only: the stages' and the rig's fields are what runs; it takes no part in
    equality, hashing (a `Simulator`'s static field) or the repr, and a
    `dataclasses.replace` of the stages or rig keeps it as it was."""

    stages: tuple
    rig: RigConfig = RigConfig()
    conventions: Optional[Conventions] = dataclasses.field(default=None, compare=False, repr=False)

    def __post_init__(self):
        if len(self.stages) not in (1, 2):
            raise ValueError(f"stages: {len(self.stages)} given, 1 or 2 supported")
        if self.conventions is not None and not isinstance(self.conventions, Conventions):
            raise ValueError(f"conventions must be a Conventions or None, got {type(self.conventions).__name__}")

    @property
    def wheel_names(self) -> tuple:
        if len(self.stages) == 1:
            return ("gear", "pinion")
        return ("input_pinion", "intermediate_gear", "intermediate_pinion", "output_gear")

    @property
    def input_wheel(self) -> str:
        """The wheel on the input (motor) shaft."""
        return self.mesh_wheels()[0][0]

    @property
    def output_wheel(self) -> str:
        """The wheel on the output (brake) shaft."""
        return self.mesh_wheels()[-1][1]

    @property
    def dof_names(self) -> tuple:
        names = [f"{d}_{w}" for w in self.wheel_names for d in WHEEL_DOFS]
        return tuple(names + ["theta_brake"])

    @property
    def n_dof(self) -> int:
        return 6 * len(self.wheel_names) + 1

    def dof(self, name: str) -> int:
        return self.dof_names.index(name)

    def mesh_wheels(self):
        """(driver, driven) wheel names of each stage."""
        if len(self.stages) == 1:
            return [("pinion", "gear")]
        return [("input_pinion", "intermediate_gear"), ("intermediate_pinion", "output_gear")]
