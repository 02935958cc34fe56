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

# The public API, imported on first use (PEP 562) so that `import gearjax` and the command
# line stay fast: a bad argument is refused before diffrax, xarray or zarr are even loaded.
_API = {
    "SimResult": "dynamics.simulate", "Simulator": "dynamics.simulate",
    "ModalSolver": "dynamics.modal",
    **{n: "dynamics.methods" for n in ("AbstractMethod", "ETDRK4", "Modal", "AbstractSolver")},
    "Conventions": "conventions",
    "RigConfig": "dynamics.train", "Stage": "dynamics.train", "TrainConfig": "dynamics.train",
    **{n: "mesh.deviations" for n in ("ProfileErrorSpec", "draw_profile_errors", "DeviationConventions",
                                      "ToothDeviations", "tooth_deviations", "load_deviations", "save_deviations")},
    "MeshExcitation": "mesh.excitation",
    **{n: "mesh.faults" for n in ("MissingTooth", "ToothBreakage", "FaceFault", "ToothDestruction", "RootCrack",
                                  "parse_fault", "faulty_gms")},
    "GearPair": "mesh.geometry", "GearPairConfig": "mesh.geometry",
    "GMSOptions": "mesh.stiffness", "PaperGMS": "mesh.stiffness", "SmoothGMS": "mesh.stiffness",
    "gms_cycle": "mesh.gms", "mesh_stiffness": "mesh.stiffness", "stiffness_table": "mesh.stiffness",
    "PRESETS": "presets", "get_preset": "presets", "get_train": "presets", "gms_options_for": "presets",
    "deviation_conventions_for": "presets", "profile_errors_for": "presets",
    "draw_keys": "random",
    "MeasurementChain": "chain", "Resonance": "chain",
    "Eccentricity": "mesh.modulation", "PitchErrorSpec": "mesh.modulation", "modulated_excitations": "dynamics.modulated",
    "condition_indicators": "diagnostics",
    **{n: "dynamics.speed" for n in ("SpeedProfile", "ConstantSpeed", "RampSpeed", "TableSpeed", "FluctuatingSpeed",
                                     "LoadProfile", "ConstantLoad", "PeriodicLoad", "RandomLoad")},
}


def __getattr__(name):
    if name in _API:
        import importlib

        value = getattr(importlib.import_module(f".{_API[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'gearjax' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_API))


__all__ = ["GearPairConfig", "GearPair", "GMSOptions", "SmoothGMS", "PaperGMS", "gms_cycle", "mesh_stiffness",
           "stiffness_table", "AbstractMethod", "ETDRK4", "Modal", "AbstractSolver", "Conventions", "PRESETS", "get_preset", "get_train", "gms_options_for", "ProfileErrorSpec",
           "draw_profile_errors", "RigConfig", "Stage", "TrainConfig", "Simulator", "SimResult", "draw_keys",
           "ModalSolver", "DeviationConventions", "ToothDeviations", "tooth_deviations", "load_deviations",
           "save_deviations", "MeshExcitation", "MissingTooth", "ToothBreakage", "FaceFault", "ToothDestruction",
           "RootCrack", "parse_fault", "faulty_gms", "deviation_conventions_for", "profile_errors_for",
           "MeasurementChain", "Resonance", "Eccentricity", "PitchErrorSpec", "modulated_excitations",
           "condition_indicators", "SpeedProfile", "ConstantSpeed", "RampSpeed", "TableSpeed", "FluctuatingSpeed",
           "LoadProfile", "ConstantLoad", "PeriodicLoad", "RandomLoad", "__version__"]
