"""gearjax: differentiable, batched helical-gear vibration simulation in JAX.

Implements Cohen, Bachar, Matania, Klein, Bortman, "A novel method for helical gear
modeling with an experimental validation", Nonlinear Dynamics (2024).
float64 is enabled on import (SI units inside).
"""
import jax

jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"

from .mesh.deviations import ProfileErrorSpec, draw_profile_errors  # noqa: E402
from .mesh.geometry import GearPair, GearPairConfig  # noqa: E402
from .dynamics.train import RigConfig, Stage, TrainConfig  # noqa: E402
from .presets import get_preset, gms_options_for  # noqa: E402
from .dynamics.simulate import Simulator  # noqa: E402
from .mesh.stiffness import GMSOptions, gms_cycle, mesh_stiffness, stiffness_table  # noqa: E402
from .presets import get_train  # noqa: E402

__all__ = ["GearPairConfig", "GearPair", "GMSOptions", "gms_cycle", "mesh_stiffness", "stiffness_table",
           "get_preset", "gms_options_for", "ProfileErrorSpec", "draw_profile_errors", "RigConfig", "Stage",
           "TrainConfig", "get_train", "Simulator", "__version__"]
