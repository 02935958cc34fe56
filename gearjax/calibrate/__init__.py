"""Gradient-based calibration of the model against measured vibration."""
from ._legacy import *  # noqa: F401,F403
from ._legacy import CalibrationConfig, CalibrationProblem, CalibrationResult, calibrate, load_measured, predict_rms  # noqa: F401
