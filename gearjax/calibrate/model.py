"""The calibrated model: a simulator with the fitted damping, error scales, gains and
noise floors, returning signals; `predict_rms` is the RMS of those signals.

Simulator: the fit's preset with its geometry overrides, numerics and damping frame (the frame it was fitted in;
"absolute" for fits older than the `damping_frame` key), phase "nominal" as in the fit,
`with_damping` of the fitted ratios, the fitted error scales on the fit's tolerances.

Signals: channel c = gain_c x H_c(the simulated acceleration [g] of the fitted model,
phase "nominal" as in the fit) + a noise floor, H_c the fitted transmission path of the
channel (one resonance, `gearjax.chain.MeasurementChain` with periodic=True: the record
filtered circularly, as the fit's spectra; none when the fit has no "path"). The fit's
model of the floor is measured^2 = (gain simulated)^2 + noise^2 (an RMS only: its
spectrum is not fitted), so it is represented as white Gaussian noise in the fit's band
(all frequencies above DC when it has none), drawn from the seed (`gearjax.random.draw_keys(seed, i)` folded with
n_stages + channel index, i.e. the streams after the stages' profile-error streams),
made orthogonal to the gear signal of its draw and scaled to a band RMS of exactly
noise_c. Every draw's band power is then gain_c^2 P_sim + noise_c^2, the fit's formula;
with noise_c = 0 nothing is added.

`predict_rms` = sqrt(mean over draws of the band power) of those signals: the definition
of the fit's loss (draws power-averaged), not `SimResult.rms()` (an amplitude average).
"""
from __future__ import annotations

import dataclasses
import functools
import math
from typing import Optional, Union

import jax
import jax.numpy as jnp
import numpy as np

from .. import _checks
from ..random import check_seed, draw_keys, stage_keys
from .basis import power_weights
from .parameters import ERROR_TERMS, zeta_per_mode
from .config import DAMPING_FRAMES, train_for
from .result import LEGACY_DAMPING_FRAME, CalibrationResult, load_fit

__all__ = ["CalibratedModel", "calibrated_model", "predict_rms", "band_power", "noise_floor"]


def band_power(y, fs_hz: float, band: Optional[tuple] = None) -> np.ndarray:
    """Mean-removed power of y (..., T) within band (Parseval, as the calibration's Gram)."""
    y = np.asarray(y)
    X = np.fft.rfft(y, axis=-1)
    return np.sum(np.abs(X) ** 2 * power_weights(y.shape[-1], fs_hz, band), axis=-1)


def noise_floor(y, rms: float, keys, fs_hz: float, band: Optional[tuple] = None) -> np.ndarray:
    """(D, T) white Gaussian noise in band, orthogonal to each draw of y (D, T), with band
    RMS exactly `rms` per draw (keys: (D,) typed keys)."""
    n = y.shape[-1]
    inside = power_weights(n, fs_hz, band) > 0

    def in_band(a):
        return np.fft.irfft(np.fft.rfft(a, axis=-1) * inside, n, axis=-1)

    z = in_band(np.asarray(jax.vmap(lambda k: jax.random.normal(k, (n,), jnp.float64))(keys)))
    yb = in_band(np.asarray(y))
    yy = np.sum(yb * yb, axis=-1, keepdims=True)
    z = z - np.sum(z * yb, axis=-1, keepdims=True) / np.where(yy > 0, yy, 1.0) * yb
    return z * (rms / np.sqrt(np.mean(z * z, axis=-1, keepdims=True)))


def _positive_map(name: str, d, lo_open: bool) -> dict:
    if not isinstance(d, dict):
        raise ValueError(f"fit: {name} must be a mapping, got {d!r}")
    return {str(k): _checks.number(f"{name}[{k}]", v, 0.0, None, lo_open=lo_open) for k, v in d.items()}


class CalibratedModel:
    """The model of a fit (module doc). Attributes: fit (the dict), preset, gains,
    noise_g {channel: value}, paths {channel: MeasurementChain}, torque_nm_per_label,
    damping, damping_frame, spec (the fitted `ProfileErrorSpec`), band_hz; `simulator`
    (built on first use): the fit's `Simulator` (the preset's train in the fit's damping
    frame) with the fitted damping (`sim.with_damping`)."""

    def __init__(self, fit: dict, preset: Optional[str] = None):
        from ..mesh.deviations import ProfileErrorSpec
        from ..presets import preset as _preset

        fit = load_fit(fit)
        preset = fit["preset"] if preset is None else preset
        if preset != fit["preset"]:
            raise ValueError(f"preset = {preset!r} does not match the fit's preset {fit['preset']!r}")
        _preset(preset)
        self.fit, self.preset = fit, preset
        self.gains = _positive_map("gain", fit["gain"], lo_open=True)
        if not self.gains:
            raise ValueError("fit: gain has no channel")
        self.noise_g = {c: 0.0 for c in self.gains}
        self.noise_g.update(_positive_map("noise_g", fit.get("noise_g") or {}, lo_open=False))
        self.torque_nm_per_label = _positive_map("torque_nm_per_label", fit.get("torque_nm_per_label") or {},
                                                 lo_open=False)
        damping = np.atleast_1d(np.asarray(fit["damping"], dtype=float))
        for i, z in enumerate(damping):
            _checks.number("damping" if damping.size == 1 else f"damping[{i}]", float(z), 0.0, 1.0, hi_open=True)
        self.damping = damping
        es = _positive_map("error_scales", fit["error_scales"], lo_open=False)
        self.spec = ProfileErrorSpec(grade=int(fit.get("grade", 7)), source=fit.get("source", "bgu"),
                                     **{f"scale_{t}": es.get(t, 1.0) for t in ERROR_TERMS})
        self.damping_frame = _checks.choice("damping_frame", fit.get("damping_frame", LEGACY_DAMPING_FRAME),
                                            DAMPING_FRAMES)
        band = fit.get("band_hz")
        self.band_hz = None if band is None else tuple(float(b) for b in band)
        self.paths = self._paths(fit.get("path") or {})

    def _paths(self, path: dict) -> dict:
        """channel -> `MeasurementChain` of the fitted path (validated by the chain)."""
        from ..chain import MeasurementChain, Resonance

        if not isinstance(path, dict):
            raise ValueError(f"fit: path must be a mapping of channel -> resonance, got {path!r}")
        out = {}
        for ch, r in path.items():
            if ch not in self.gains:
                raise ValueError(f"fit: path[{ch!r}] names no channel of the fit (channels: {', '.join(self.gains)})")
            if not isinstance(r, dict) or set(r) != {"freq_hz", "zeta", "gain"}:
                raise ValueError(f"fit: path[{ch!r}] must have the keys freq_hz, zeta and gain, got {r!r}")
            out[ch] = MeasurementChain(resonances=(Resonance(**r),), direct_gain=1.0, periodic=True)
        return out

    @functools.cached_property
    def simulator(self):
        from ..dynamics.simulate import Simulator

        f = self.fit
        sim = Simulator(train_for(self.preset, self.damping_frame, f.get("geometry")), fs_hz=f["fs_hz"],
                        duration_s=f["duration_s"], settle_s=f.get("settle_s", 0.05),
                        max_step_us=f.get("max_step_us", 10.0), channels=tuple(self.gains), phase="nominal",
                        oversample=int(f.get("oversample", 1)))
        return sim.with_damping(zeta_per_mode(self.damping, len(sim.natural_frequencies_hz)))

    def load_for(self, load_nm=None, load_label=None) -> float:
        """The brake torque [N m]: load_nm, or the fitted torque of load_label (one of them)."""
        if (load_nm is None) == (load_label is None):
            raise ValueError("load_nm / load_label: give exactly one (a torque [N m] or a load label of the fit)")
        if load_label is not None:
            return self.torque_nm_per_label[_checks.choice("load_label", load_label, tuple(self.torque_nm_per_label))]
        return _checks.number("load_nm", load_nm, 0.0, 1e6, unit="N m")

    def simulate(self, speed_rps, load_nm=None, load_label=None, draws: int = 4, seed: int = 0):
        """`SimResult` of `draws` profile-error draws from `seed` at speed_rps [rps] and the
        load (load_nm [N m] or load_label); channels in g (gain x simulated + noise floor);
        meta["predicted_rms_g"]: the fit's RMS of these signals (`predict_rms`)."""
        load = self.load_for(load_nm, load_label)
        _checks.number("speed_rps", speed_rps, 0.0, 1000.0, lo_open=True, unit="rps")
        draws = _checks.integer("draws", draws, 1, 1_000_000)
        check_seed(seed)
        res = self.simulator.simulate(speed_rps, load, spec=self.spec, seed=seed, draws=draws)
        channels = self._calibrated(res.channels, seed)
        fs = res.fs_hz
        meta = {**res.meta, "preset": self.preset, "calibrated": True, "gain": self.gains, "noise_g": self.noise_g,
                "path": {ch: dataclasses.asdict(c.resonances[0]) for ch, c in self.paths.items()},
                "damping": self.damping.tolist(), "damping_frame": self.damping_frame,
                "error_scales": {t: getattr(self.spec, f"scale_{t}") for t in ERROR_TERMS}, "band_hz": self.band_hz,
                "predicted_rms_g": {ch: math.sqrt(float(np.mean(band_power(y, fs, self.band_hz))))
                                    for ch, y in channels.items()}}
        return type(res)(t=res.t, channels=channels, fs_hz=fs, speed_rps=res.speed_rps, load_nm=res.load_nm,
                         meta=meta)

    def _calibrated(self, channels: dict, seed: int) -> dict:
        """gain x simulated + the noise floor (module doc), per channel."""
        sim = self.simulator
        out = {}
        for i, (ch, y) in enumerate(channels.items()):
            if ch in self.paths:
                y = np.asarray(self.paths[ch].filter(y, sim.fs_hz))
            y = self.gains[ch] * y
            if self.noise_g[ch] > 0:
                keys = stage_keys(draw_keys(seed, np.arange(y.shape[0])), len(sim.train.stages) + i)
                y = y + noise_floor(y, self.noise_g[ch], keys, sim.fs_hz, self.band_hz)
            out[ch] = y
        return out

    def predict_rms(self, speed_rps, load_nm=None, load_label=None, draws: int = 4, seed: int = 0) -> dict:
        """RMS [g] per channel at one operating point: sqrt(mean over draws of the band
        power) of `simulate`'s signals."""
        return self.simulate(speed_rps, load_nm, load_label, draws, seed).meta["predicted_rms_g"]


def calibrated_model(fit: Union[str, dict, CalibrationResult], preset: Optional[str] = None) -> CalibratedModel:
    """The calibrated model of a fit (JSON path, dict or `CalibrationResult`); preset, if
    given, must be the fit's."""
    if isinstance(fit, CalibrationResult):
        fit = fit.to_dict()
    return CalibratedModel(fit, preset)


def predict_rms(fit, preset: Optional[str] = None, speed_rps: float = 40.0, load_nm: Optional[float] = None,
                load_label: Optional[str] = None, draws: int = 4, seed: int = 0) -> dict:
    """RMS [g] per channel of the calibrated model of `fit` at one operating point
    (`calibrated_model(fit, preset).predict_rms(...)`)."""
    return calibrated_model(fit, preset).predict_rms(speed_rps, load_nm, load_label, draws, seed)
