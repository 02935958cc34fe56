"""Gradient-based calibration of the model against measured vibration levels.

Modules, one idea each: `targets` (the measured table), `parameters` (free parameters,
bounds, the sigmoid-log transform), `config` (`CalibrationConfig`), `basis` (the basis
solves of the linear time-varying model and their Gram matrices), `loss` (the
`Objective`), `problem` (`CalibrationProblem`: targets + parameters + basis), `optimise`
(Adam, L-BFGS, variable projection), `uncertainty` (Gauss-Newton), `result`
(`CalibrationResult`, the fit JSON), `fit` (`calibrate`) and `model` (the calibrated
model that returns signals, and `predict_rms` built on it). docs/calibration.md has the
method and the PHM09 fit.
"""
from .basis import Basis
from .config import CalibrationConfig
from .fit import calibrate
from .model import CalibratedModel, calibrated_model, predict_rms
from .parameters import DEFAULT_BOUNDS, FREE_GROUPS, Parameters
from .problem import CalibrationProblem
from .result import CalibrationResult, jsonable, load_fit
from .targets import SPEED_COLUMNS, Targets, load_measured

__all__ = ["CalibrationConfig", "CalibrationProblem", "CalibrationResult", "CalibratedModel", "Basis", "Parameters",
           "Targets", "calibrate", "calibrated_model", "predict_rms", "load_measured", "load_fit", "jsonable",
           "FREE_GROUPS", "DEFAULT_BOUNDS", "SPEED_COLUMNS"]
