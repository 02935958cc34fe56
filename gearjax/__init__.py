"""gearjax: differentiable, batched helical-gear vibration simulation in JAX.

Implements Cohen, Bachar, Matania, Klein, Bortman, "A novel method for helical gear
modeling with an experimental validation", Nonlinear Dynamics (2024).

Importing gearjax enables float64 in JAX (`jax_enable_x64`): the model is specified in
float64 and SI units throughout (mesh stiffness ~1e8 N/m against deflections ~1e-6 m);
this is the package's one global setting. Nothing else changes on import (figures are
built without pyplot, so a notebook's matplotlib backend is left alone).
"""
from importlib import metadata as _metadata

import jax

jax.config.update("jax_enable_x64", True)

try:
    __version__ = _metadata.version("gearjax")
except _metadata.PackageNotFoundError:  # pragma: no cover - a source tree that is not installed
    __version__ = "0+unknown"

from .dynamics.simulate import SimResult, Simulator  # noqa: E402
from .dynamics.train import RigConfig, Stage, TrainConfig  # noqa: E402
from .mesh.deviations import ProfileErrorSpec, draw_profile_errors  # noqa: E402
from .mesh.geometry import GearPair, GearPairConfig  # noqa: E402
from .mesh.stiffness import (GMSOptions, PaperGMS, SmoothGMS, gms_cycle, mesh_stiffness,  # noqa: E402
                             stiffness_table)
from .presets import PRESETS, get_preset, get_train, gms_options_for  # noqa: E402
from .random import draw_keys  # noqa: E402

__all__ = ["GearPairConfig", "GearPair", "GMSOptions", "SmoothGMS", "PaperGMS", "gms_cycle", "mesh_stiffness",
           "stiffness_table", "PRESETS", "get_preset", "get_train", "gms_options_for", "ProfileErrorSpec",
           "draw_profile_errors", "RigConfig", "Stage", "TrainConfig", "Simulator", "SimResult", "draw_keys",
           "__version__"]
