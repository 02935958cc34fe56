"""Dataset specs: the TOML file that defines a grid of simulated samples.

A `DatasetSpec` defines the samples

    product(presets, grades, speeds_rps, loads_nm) x draws

listed with the draw varying fastest, then load, speed, grade, and preset slowest; a
sample's position is its *global sample index* g, and its profile errors come from
`gearjax.random.draw_keys(seed, [g])` (fold_in(key(seed), g)). JAX folds in 32-bit data
(https://docs.jax.dev/en/latest/_autosummary/jax.random.fold_in.html), so a spec has at
most 2^32 samples: beyond that two samples would share a key.

`speeds_rps` and `loads_nm` may instead be random axes, a table naming a distribution
(`gearjax.datasets.axes`: uniform, log-uniform, bounded normal, choice), e.g.
`speeds_rps = {dist = "uniform", low = 10.0, high = 40.0}`: the axis then counts once in
the grid and sample g draws its value from (seed, g, the axis name) only, stored as the
sample's label like a grid value (so chunking and batch width change nothing).

Further axes (each a grid list or a distribution table, stored as per-sample labels; all
optional, absent = the model's defaults, and an absent axis leaves the sample order and
the stored bits of a spec unchanged): `grades` may be random (dist "choice" or "integer");
`faults` (`gearjax.datasets.fault_axis`: "healthy", fault spec strings or tables with
random sizes; a grid axis after `grades`); and, after `loads_nm`, `zeta` (rig modal
damping ratio), the modulation `ecc_pinion_um`, `ecc_gear_um` [um], `ecc_phase_pinion_deg`,
`ecc_phase_gear_deg` [deg] (`Eccentricity`), `pitch_grade` (ISO 1328-1:2013 class) or
`f_pt_um` [um] (`PitchErrorSpec`), and the measurement chain `snr_db` [dB],
`path_resonance_hz` [Hz], `path_zeta`, `path_gain` (`MeasurementChain`, one resonance,
applied after the simulation), the speed and load profiles `speed_end_rps`,
`speed_fluct_pct`, `speed_fluct_bw_hz`, `load_fluct_pct`, `load_fluct_order`,
`load_fluct_hz`, `load_fluct_bw_hz` (`gearjax.datasets.profile_axis`, method "etdrk4"),
the rig's `bearing_stiffness_n_per_m` [N/m] and `tilt_stiffness_nm_per_rad` [N m/rad];
geometry `module_mm`, `teeth_pinion`, `teeth_gear`, `helix_angle_deg`, `face_width_mm`
(first stage; group-level axes right after `presets`: a grid value is one assembly per
group; module, helix angle and face width may be random, one assembly per sample,
`gearjax.datasets.lanes`; a random teeth count, dist choice or integer, is one assembly
and solver per drawn count, `runner._teeth_block`). A sample's random value is drawn from
(seed, g, the key) (fault sizes: "faults[i].<field>").

Every value is checked with `gearjax._checks` when the spec is built, and unknown keys
are errors naming the key (TOML: https://toml.io/en/v1.0.0). No Simulator is built:
channels are checked against each train's channel table, operating points against
the sampling rate.
"""
from __future__ import annotations

import dataclasses
import difflib
import functools
import json
import math
import tomllib
from pathlib import Path
from typing import Optional

import numpy as np

from .. import _checks
from ..random import check_seed
from .axes import RandomAxis, parse_axis
from .profile_axis import PROFILE_AXES, check_profiles

__all__ = ["DatasetSpec", "load_spec", "MAX_SAMPLES", "TOP_KEYS", "ADVANCED_KEYS"]

#: optional per-sample axes after loads_nm: key -> (valid range lo, hi, lo_open, unit)
EXTRA_AXES = {"zeta": (0.0, 0.999, False, ""),
              "ecc_pinion_um": (0.0, 1000.0, False, "um"), "ecc_gear_um": (0.0, 1000.0, False, "um"),
              "ecc_phase_pinion_deg": (-360.0, 360.0, False, "deg"),
              "ecc_phase_gear_deg": (-360.0, 360.0, False, "deg"),
              "pitch_grade": (1, 11, False, ""), "f_pt_um": (0.0, 1000.0, False, "um"),
              "snr_db": (-40.0, 200.0, False, "dB"), "path_resonance_hz": (0.0, 1e7, True, "Hz"),
              "path_zeta": (0.0, 10.0, True, ""), "path_gain": (-1e6, 1e6, False, ""),
              **PROFILE_AXES,
              "bearing_stiffness_n_per_m": (0.0, 1e13, True, "N/m"),
              "tilt_stiffness_nm_per_rad": (0.0, 1e13, True, "N m/rad")}
#: rig axes: per-sample `RigConfig` fields (one assembled system per sample, `lanes`)
RIG_KEYS = ("bearing_stiffness_n_per_m", "tilt_stiffness_nm_per_rad")
#: geometry axes (a grid value is a group's assembly; random module, helix, face width: per sample), overriding the
#: first stage of every preset (`presets.get_train(name, **overrides)`): key -> (lo, hi, lo_open, integer,
#: unit); `GearPairConfig` checks the rest (e.g. undercut, contact ratio)
GEOMETRY_AXES = {"module_mm": (0.0, 100.0, True, False, "mm"), "teeth_pinion": (3, 100_000, False, True, ""),
                 "teeth_gear": (3, 100_000, False, True, ""), "helix_angle_deg": (0.0, 45.0, False, False, "deg"),
                 "face_width_mm": (0.0, 2000.0, True, False, "mm")}
MODULATION_KEYS = ("ecc_pinion_um", "ecc_gear_um", "ecc_phase_pinion_deg", "ecc_phase_gear_deg", "pitch_grade",
                   "f_pt_um")
CHAIN_KEYS = ("snr_db", "path_resonance_hz", "path_zeta", "path_gain")
TOP_KEYS = ("presets", "speeds_rps", "loads_nm", "grades", "draws", "duration_s", "settle_s",
            "fs_hz", "channels", "seed", "source", "method", "precision", "faults") + tuple(EXTRA_AXES) \
    + tuple(GEOMETRY_AXES) + ("oversample",)
OPTIONAL_KEYS = ("faults",) + tuple(EXTRA_AXES) + tuple(GEOMETRY_AXES) + ("oversample",)   # omitted from to_dict when absent (None)
#: methods of a dataset (`gearjax.dynamics.methods`): "modal" (`Modal`, the fast batched
#: method, default) or "etdrk4" (`ETDRK4`, dense ETDRK4 at the Simulator's step)
METHODS = ("modal", "etdrk4")
#: earlier names of keys, read as the current ones (stores written before the rename)
RENAMED_KEYS = {"solver": "method"}
PRECISIONS = ("float64", "float32")
ADVANCED_KEYS = ("vmap_width", "force_invalid_samples", "max_abs")
REQUIRED_KEYS = ("presets", "speeds_rps", "loads_nm", "grades", "draws", "duration_s", "fs_hz")
MAX_SAMPLES = 2**32          # distinct 32-bit fold_in indices
MAX_TEETH_VALUES = 64        # distinct teeth counts of a random teeth axis


@dataclasses.dataclass(frozen=True)
class DatasetSpec:
    """A dataset definition (validated at construction; plain values only).

    presets: train presets (`gearjax.presets.preset_names()`); speeds_rps: input speeds
    [rev/s]; loads_nm: output torques [N m]; grades: quality grades of `source` (0 of
    "bgu" = ideal gears); draws: random draws per combination; duration_s: kept signal
    [s]; settle_s: discarded transient [s] (None: the Simulator's default); fs_hz:
    sampling rate [Hz] (>= 6 x mesh frequency); channels: Simulator output channels;
    seed: root PRNG seed; method: "modal" (default) or "etdrk4" (`METHODS`; the key
    `solver` of earlier specs is read as `method`);
    precision: the modal solver's arithmetic, "float64" (default) or "float32" (stores are
    float32 either way; docs/performance.md has the accuracy); oversample: q (default
    none, i.e. 1): simulate on a grid q times finer and low-pass the accelerations before
    sampling at fs_hz (`gearjax.dynamics.antialias`: what a data-acquisition front end does;
    needs settle_s >= 25 / fs_hz; costs about q times the solve). Advanced: vmap_width: compiled batch width (fixes the float
    rounding, see `gearjax.datasets.runner`); force_invalid_samples: global indices
    whose output is replaced by NaN (to test the invalid-draw path); max_abs: largest
    plausible |signal| (channel units); larger values flag the draw invalid.

    Optional axes (a list: grid values; a table: a distribution, `gearjax.datasets.axes`;
    None: absent): grades may be a table (dist "choice" or "integer"); faults: list of
    "healthy", fault spec strings or tables (`gearjax.datasets.fault_axis`; modal solver,
    or etdrk4 with fixed sizes); zeta: modal damping ratio of every mode [0, 1) (replaces
    the rig's); ecc_pinion_um / ecc_gear_um: eccentricity [um] and ecc_phase_pinion_deg /
    ecc_phase_gear_deg its phase [deg] (`gearjax.mesh.modulation.Eccentricity`, first
    stage); pitch_grade: ISO 1328-1:2013 flank tolerance class 1..11, or f_pt_um: single
    pitch tolerance [um] (F_p = 3 f_pt) of random pitch deviations (`PitchErrorSpec`);
    snr_db: sensor noise [dB]; path_resonance_hz [Hz], path_zeta, path_gain: one
    transmission-path resonance (`gearjax.chain.MeasurementChain`, applied to the
    acceleration channels after the simulation, noise keys `noise_keys(seed, [g])` with
    the channel index folded in). Each is stored as a per-sample label of the same name
    (faults: fault, fault_type, fault_wheel, fault_tooth, fault_<size>).
    Geometry: module_mm, teeth_pinion, teeth_gear, helix_angle_deg, face_width_mm override
    the first stage of every preset (`gearjax.presets.get_train(name, **overrides)`); grid
    values make groups, each with its own Simulator and solver; module_mm,
    helix_angle_deg and face_width_mm may be random (the group's assembly at mid-range,
    each sample its own assembly, GMS and draw: `gearjax.datasets.lanes`), and the teeth
    counts (dist choice or integer, at most MAX_TEETH_VALUES values: a Simulator and
    solver per drawn count).
    """

    presets: tuple
    speeds_rps: tuple
    loads_nm: tuple
    grades: tuple
    draws: int
    duration_s: float
    fs_hz: float
    settle_s: Optional[float] = None
    channels: tuple = ("vertical", "horizontal")
    seed: int = 0
    source: str = "bgu"
    method: str = "modal"
    precision: str = "float64"
    oversample: Optional[int] = None
    vmap_width: int = 8
    force_invalid_samples: tuple = ()
    max_abs: float = 1e6
    faults: Optional[tuple] = None
    zeta: Optional[tuple] = None
    ecc_pinion_um: Optional[tuple] = None
    ecc_gear_um: Optional[tuple] = None
    ecc_phase_pinion_deg: Optional[tuple] = None
    ecc_phase_gear_deg: Optional[tuple] = None
    pitch_grade: Optional[tuple] = None
    f_pt_um: Optional[tuple] = None
    snr_db: Optional[tuple] = None
    path_resonance_hz: Optional[tuple] = None
    path_zeta: Optional[tuple] = None
    path_gain: Optional[tuple] = None
    speed_end_rps: Optional[tuple] = None
    speed_fluct_pct: Optional[tuple] = None
    speed_fluct_bw_hz: Optional[tuple] = None
    load_fluct_pct: Optional[tuple] = None
    load_fluct_order: Optional[tuple] = None
    load_fluct_hz: Optional[tuple] = None
    load_fluct_bw_hz: Optional[tuple] = None
    bearing_stiffness_n_per_m: Optional[tuple] = None
    tilt_stiffness_nm_per_rad: Optional[tuple] = None
    module_mm: Optional[tuple] = None
    teeth_pinion: Optional[tuple] = None
    teeth_gear: Optional[tuple] = None
    helix_angle_deg: Optional[tuple] = None
    face_width_mm: Optional[tuple] = None

    def __post_init__(self):
        for name, value in _validated(self).items():
            object.__setattr__(self, name, value)
        _check_physics(self)

    # ------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, d: dict) -> "DatasetSpec":
        """From the parsed TOML (top-level keys, optional [advanced] table)."""
        if not isinstance(d, dict):
            raise ValueError("spec must be a table")
        kw = {}
        for k, v in d.items():
            if k == "advanced":
                if not isinstance(v, dict):
                    raise ValueError(f"advanced must be a table, got {v!r}")
                for ak, av in v.items():
                    _known(f"advanced.{ak}", ak, ADVANCED_KEYS)
                    kw[ak] = av
            else:
                if k in RENAMED_KEYS:
                    if RENAMED_KEYS[k] in d:
                        raise ValueError(f"{k}: the earlier name of {RENAMED_KEYS[k]!r}; give one of them")
                    k = RENAMED_KEYS[k]
                _known(k, k, TOP_KEYS + ("advanced",))
                kw[k] = v
        for k in REQUIRED_KEYS:
            if k not in kw:
                raise ValueError(f"{k}: required key is missing")
        return cls(**kw)

    @classmethod
    def from_toml(cls, text: str) -> "DatasetSpec":
        try:
            d = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"spec: malformed TOML: {e}") from None
        return cls.from_dict(d)

    def to_dict(self) -> dict:
        """Plain dict in the TOML layout (settle_s omitted when None)."""
        d = {k: _plain(getattr(self, k)) for k in TOP_KEYS}
        for k in ("settle_s",) + OPTIONAL_KEYS:
            if d[k] is None:
                del d[k]
        d["advanced"] = {k: _plain(getattr(self, k)) for k in ADVANCED_KEYS}
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def to_toml(self) -> str:
        d = self.to_dict()
        adv = d.pop("advanced")
        lines = [f"{k} = {_toml_value(v)}" for k, v in d.items()] + ["", "[advanced]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in adv.items()]
        return "\n".join(lines) + "\n"

    # ------------------------------------------------------------ grid
    @property
    def grid_names(self) -> tuple:
        """The spec keys of the grid's axes, slowest first (then the draws): presets,
        grades, faults (if given), speeds_rps, loads_nm, then the optional axes given."""
        opt = tuple(k for k in EXTRA_AXES if getattr(self, k) is not None)
        return ("presets",) + self.geometry_keys + ("grades",) + (("faults",) if self.faults is not None else ()) + \
            ("speeds_rps", "loads_nm") + opt

    @property
    def geometry_keys(self) -> tuple:
        """The geometry axes the spec has (`GEOMETRY_AXES`)."""
        return tuple(k for k in GEOMETRY_AXES if getattr(self, k) is not None)

    @property
    def grid_shape(self) -> tuple:
        """Lengths of the `grid_names` axes and the draws: the sample order, slowest
        first ((presets, grades, speeds, loads, draws) for a spec without optional axes)."""
        return tuple(_n(getattr(self, k)) for k in self.grid_names) + (self.draws,)

    @property
    def group_size(self) -> int:
        """Samples per (preset, geometry, grade[, fault]) group (contiguous in the sample order)."""
        k = 2 + len(self.geometry_keys) + (self.faults is not None)
        return math.prod(self.grid_shape[k:])

    def geometry_of(self, g: int) -> dict:
        """The geometry overrides of sample g's group ({} without geometry axes): its grid
        values, and the mid-range value of each random geometry axis (the group's nominal
        assembly; each sample's own value is its label, `lane_geometry_keys`)."""
        lab = self.labels([g])
        return {k: _mid(getattr(self, k)) if k in self.lane_geometry_keys else lab[k][0].item()
                for k in self.geometry_keys}

    @property
    def lane_geometry_keys(self) -> tuple:
        """The continuous geometry axes drawn per sample (module, helix angle, face width:
        one assembly per sample, `lanes`)."""
        return tuple(k for k in self.geometry_keys
                     if isinstance(getattr(self, k), RandomAxis) and not GEOMETRY_AXES[k][3])

    @property
    def random_teeth_keys(self) -> tuple:
        """The teeth counts drawn per sample (each drawn count is an assembly of its own, run
        on its own solver: `runner.simulate_samples` splits a block by them)."""
        return tuple(k for k in self.geometry_keys if isinstance(getattr(self, k), RandomAxis) and GEOMETRY_AXES[k][3])

    @property
    def random_axes(self) -> tuple:
        """Names of the parameters drawn per sample (`gearjax.datasets.axes`)."""
        out = [k for k in self.grid_names if isinstance(getattr(self, k), RandomAxis)]
        for e in self.faults or ():
            out += [ax.name for _, ax in e.random]
        return tuple(out)

    @property
    def n_samples(self) -> int:
        return math.prod(self.grid_shape)

    @property
    def n_time(self) -> int:
        return int(round(self.duration_s * self.fs_hz))

    @property
    def sample_values(self) -> int:
        """Stored values per sample (channels x time)."""
        return len(self.channels) * self.n_time

    def labels(self, indices=None) -> dict:
        """Per-sample labels (numpy arrays) of the global `indices` (default: all, in order)."""
        from .fault_axis import fault_labels

        g = np.arange(self.n_samples, dtype=np.int64) if indices is None else np.asarray(indices, dtype=np.int64)
        pos = dict(zip(self.grid_names, np.unravel_index(g, self.grid_shape)))

        def axis(k):
            v = getattr(self, k)
            return v.sample(self.seed, g) if isinstance(v, RandomAxis) else np.asarray(v, np.float64)[pos[k]]

        out = {"sample": g, "preset": np.asarray(self.presets, dtype=object)[pos["presets"]],
               "grade": axis("grades").astype(np.int64), "speed_rps": axis("speeds_rps"),
               "load_nm": axis("loads_nm"), "draw": np.unravel_index(g, self.grid_shape)[-1].astype(np.int64)}
        if self.faults is not None:
            out.update(fault_labels(self.faults, pos["faults"], self.seed, g))
        for k in EXTRA_AXES:
            if getattr(self, k) is not None:
                out[k] = axis(k).astype(np.int64) if k == "pitch_grade" else axis(k)
        for k in self.geometry_keys:
            out[k] = axis(k).astype(np.int64) if GEOMETRY_AXES[k][3] else axis(k)
        return out


def load_spec(path) -> DatasetSpec:
    """Read and validate a spec TOML file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"--spec {path}: file does not exist")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"--spec {path}: cannot read ({e})") from None
    return DatasetSpec.from_toml(text)


# ---------------------------------------------------------------- validation
def _known(label: str, key: str, valid: tuple) -> None:
    if key not in valid:
        near = difflib.get_close_matches(key, valid, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise ValueError(f"{label}: unknown key{hint}; valid: {', '.join(valid)}")


def _string_list(name: str, v) -> tuple:
    if not isinstance(v, (list, tuple)) or not v or not all(isinstance(x, str) for x in v):
        raise ValueError(f"{name} must be a non-empty list of strings, got {v!r}")
    if len(set(v)) != len(v):
        raise ValueError(f"{name} has duplicate values: {list(v)}")
    return tuple(v)


def _validated(s: DatasetSpec) -> dict:
    """The normalised field values (ValueError naming the first bad key)."""
    from ..mesh.tolerances import SOURCES
    from ..presets import preset

    presets = _string_list("presets", s.presets)
    for i, p in enumerate(presets):
        try:
            preset(p)
        except ValueError as e:
            raise ValueError(f"presets[{i}]: {e}") from None
    v = {"presets": presets,
         "speeds_rps": _values_or_axis("speeds_rps", s.speeds_rps, 0.0, 1000.0, lo_open=True, unit="rps"),
         "loads_nm": _values_or_axis("loads_nm", s.loads_nm, 0.0, 1e6, unit="N m"),
         "source": _checks.choice("source", s.source, SOURCES),
         "grades": _grades(s.grades, s.source),
         "duration_s": _checks.number("duration_s", s.duration_s, 0.0, None, lo_open=True, unit="s"),
         "fs_hz": _checks.number("fs_hz", s.fs_hz, 0.0, 1e8, lo_open=True, unit="Hz"),
         "settle_s": _checks.number("settle_s", s.settle_s, 0.0, None, unit="s", optional=True),
         "channels": _string_list("channels", s.channels),
         "seed": check_seed(s.seed),
         "method": _checks.choice("method", s.method, METHODS),
         "precision": _checks.choice("precision", s.precision, PRECISIONS),
         "oversample": None if s.oversample is None else _checks.integer("oversample", s.oversample, 1, 64),
         "vmap_width": _checks.integer("advanced.vmap_width", s.vmap_width, 1, 4096),
         "max_abs": _checks.number("advanced.max_abs", s.max_abs, 0.0, None, lo_open=True)}
    v.update(_geometry_axes(s, presets))
    v.update(_optional_axes(s, presets, v))
    combos = math.prod(_n(x) for x in (presets, v["grades"], v["faults"], v["speeds_rps"], v["loads_nm"],
                                       *(v[k] for k in EXTRA_AXES), *(v[k] for k in GEOMETRY_AXES))
                       if x is not None)
    v["draws"] = _checks.integer("draws", s.draws, 1, MAX_SAMPLES // combos,
                                 note=f"at most 2^32 samples: the draw keys fold in a 32-bit index; "
                                      f"{combos} combinations")
    n_time = int(round(v["duration_s"] * v["fs_hz"]))
    if n_time < 2:
        raise ValueError(f"duration_s = {_checks.fmt(s.duration_s)} is outside its valid range "
                         f"[{2 / v['fs_hz']:g}, inf) s (fewer than 2 samples at fs_hz = {v['fs_hz']:g})")
    n = combos * v["draws"]
    fi = _checks.number_list("advanced.force_invalid_samples", s.force_invalid_samples, 0, n - 1,
                             min_len=0, integer_values=True, unique=False)
    v["force_invalid_samples"] = tuple(sorted(set(fi)))
    if v["oversample"] is not None and v["oversample"] > 1 and v["settle_s"] is not None \
            and v["settle_s"] * v["fs_hz"] < 25 - 1e-9:
        raise ValueError(f"settle_s = {_checks.fmt(s.settle_s)} is outside its valid range with oversample = "
                         f"{v['oversample']}: [{25 / v['fs_hz']:g}, inf) s (the anti-alias filter's reach)")
    if v["precision"] != "float64":
        from ..dynamics.methods import refuse

        refuse(v["method"], "float32", f"precision = {v['precision']!r}")
    return v


def _geometry_axes(s: DatasetSpec, presets) -> dict:
    """The geometry grids (None where absent); every combination must give a valid first
    stage of every preset (ValueError naming the key)."""
    v = {}
    for k, (lo, hi, lo_open, integer, unit) in GEOMETRY_AXES.items():
        x = getattr(s, k)
        v[k] = None if x is None else _values_or_axis(k, x, lo, hi, lo_open=lo_open, unit=unit, integer=integer)
        if isinstance(v[k], RandomAxis) and integer and len(_values(v[k])) > MAX_TEETH_VALUES:
            raise ValueError(f"{k}: a random teeth count takes at most {MAX_TEETH_VALUES} values (each is an "
                             f"assembly and a compiled solver of its own), got {len(_values(v[k]))}")
    for p in presets:
        for geo in geometries(v):
            _train(p, geo)
    return v


def geometries(v) -> list:
    """Every combination of the geometry grids in a dict of spec values ([{}] if none); a
    random axis contributes its bounds and its mid-range value (the checks' corners and
    the group's nominal assembly)."""
    import itertools

    keys = [k for k in GEOMETRY_AXES if v.get(k) is not None]
    vals = [(_values(v[k]) if GEOMETRY_AXES[k][3] else (v[k].bounds[0], _mid(v[k]), v[k].bounds[1]))
            if isinstance(v[k], RandomAxis) else v[k] for k in keys]
    return [dict(zip(keys, c)) for c in itertools.product(*vals)]


def _values(ax: RandomAxis) -> tuple:
    """Every value an integer axis (dist choice or integer) can take."""
    if ax.dist == "choice":
        return tuple(int(x) for x in ax.values)
    return tuple(range(int(ax.low), int(ax.high) + 1))


def _mid(ax: RandomAxis) -> float:
    """The mid-range value of a random axis."""
    lo, hi = ax.bounds
    return 0.5 * (lo + hi)


def _where(preset: str, geometry: dict) -> str:
    return f"preset {preset}" + ("" if not geometry else " with " + ", ".join(f"{k} = {x:g}" for k, x in geometry.items()))


def _train(preset: str, geometry: dict):
    """The preset's train with the first stage's geometry overrides (ValueError naming them)."""
    from ..presets import get_train

    if not geometry:
        return get_train(preset)
    try:
        return get_train(preset, **geometry)
    except ValueError as e:
        raise ValueError(f"{e} ({_where(preset, geometry)})") from None


def _optional_axes(s: DatasetSpec, presets, geo: dict) -> dict:
    """The faults axis and the optional numeric axes (None where absent), with the checks
    that involve several keys."""
    from .fault_axis import parse_faults

    trains = [(_where(p, g), _train(p, g)) for p in presets for g in geometries(geo)]
    v = {"faults": None if s.faults is None else parse_faults(s.faults, presets, trains, geo["method"])}
    for k, (lo, hi, lo_open, unit) in EXTRA_AXES.items():
        x = getattr(s, k)
        if x is None:
            v[k] = None
        elif k == "pitch_grade":
            v[k] = _values_or_axis(k, x, lo, hi, unit=unit, integer=True)
        else:
            v[k] = _values_or_axis(k, x, lo, hi, lo_open=lo_open, unit=unit)
    for phase, amp in (("ecc_phase_pinion_deg", "ecc_pinion_um"), ("ecc_phase_gear_deg", "ecc_gear_um")):
        if v[phase] is not None and v[amp] is None:
            raise ValueError(f"{phase}: needs {amp} (an eccentricity phase without its amplitude)")
    if v["pitch_grade"] is not None and v["f_pt_um"] is not None:
        raise ValueError("f_pt_um: give pitch_grade or f_pt_um, not both")
    if v["path_resonance_hz"] is None:
        for k in ("path_zeta", "path_gain"):
            if v[k] is not None:
                raise ValueError(f"{k}: needs path_resonance_hz (the transmission path's resonance)")
    return v


def _n(v) -> int:
    """Grid length of a parameter: its number of values, 1 for a random axis."""
    return 1 if isinstance(v, RandomAxis) else len(v)


def _values_or_axis(name, v, lo, hi, *, lo_open: bool = False, unit: str = "", integer: bool = False):
    """A grid (list of numbers) or a random axis (a distribution table, or a `RandomAxis`)."""
    if isinstance(v, RandomAxis):
        v = v.to_dict()
    if isinstance(v, dict):
        return parse_axis(name, v, lo, hi, lo_open=lo_open, unit=unit, integer=integer)
    return _checks.number_list(name, v, lo, hi, lo_open=lo_open, unit=unit, integer_values=integer)


def _grades(grades, source):
    """A grid of grades, or a random grade (dist "choice" or "integer"), each valid for source."""
    from ..mesh.deviations import ProfileErrorSpec

    if isinstance(grades, (dict, RandomAxis)):
        out = _values_or_axis("grades", grades, 0, 100, integer=True)
        vals = out.values if out.dist == "choice" else tuple(range(int(out.low), int(out.high) + 1))
        label = "grades.values" if out.dist == "choice" else "grades.high"
    else:
        out = vals = _checks.number_list("grades", grades, integer_values=True)
        label = "grades"
    for i, g in enumerate(vals):
        try:
            ProfileErrorSpec(grade=int(g), source=source)
        except ValueError as e:
            where = f"{label}[{i}]" if label != "grades.high" else f"grades (grade {int(g)})"
            raise ValueError(f"{where}: {e}") from None
    return out


def _check_physics(s: DatasetSpec) -> None:
    """Channels of every preset's train, and fs >= 6 x the mesh frequency at every speed
    (`dynamics.simulate.check_operating_point`: twice the third mesh harmonic)."""
    from ..dynamics.simulate import channel_rows, check_operating_point
    from ..mesh.modulation import PitchErrorSpec

    peak = check_profiles(s)        # (largest speed, torque) of the speed and load axes and profiles
    for p, geometry in ((p, g) for p in s.presets for g in geometries({k: getattr(s, k) for k in GEOMETRY_AXES})):
        train = _train(p, geometry)
        p = _where(p, geometry)[len("preset "):]
        try:
            channel_rows(train, s.channels)
        except ValueError as e:
            raise ValueError(f"{str(e).split(';')[0]} (preset {p})") from None
        try:
            check_operating_point(train, s.fs_hz, *peak)
        except ValueError as e:
            raise ValueError(f"{e} (preset {p})") from None
        if s.zeta is not None and train.rig.damping != "modal":
            raise ValueError(f"zeta: the rig of preset {p} has {train.rig.damping!r} damping, not modal")
        geo = train.stages[0].geometry
        if any(getattr(s, k) is not None for k in MODULATION_KEYS[:4]) and geo.crowning_um > 0:
            raise ValueError(f"ecc_pinion_um: eccentricity on a crowned stage is not supported (preset {p})")
        if s.pitch_grade is not None:
            for a in _bounds_of(s.pitch_grade):
                try:
                    PitchErrorSpec(grade=int(a)).tolerances_um(geo)
                except ValueError as e:
                    raise ValueError(f"pitch_grade: {e} (preset {p})") from None
    _check_lane_geometry(s)
    if s.faults is not None:
        from ..dynamics.methods import refuse

        for e in s.faults:
            if e.random:
                refuse(s.method, "random_fault_sizes", f"faults[{e.index}].{e.random[0][0]} (a random fault size)")
    if s.path_resonance_hz is not None:
        # the chain's linear convolution: the path's response decays within the record
        # (14 time constants, `MeasurementChain.check_signal`)
        zmin = 0.05 if s.path_zeta is None else min(_bounds_of(s.path_zeta))
        fmin = min(_bounds_of(s.path_resonance_hz))
        decay = 14.0 / (2 * math.pi * zmin * fmin)
        if decay > s.duration_s:
            key = "path_zeta" if s.path_zeta is not None else "path_resonance_hz"
            raise ValueError(f"{key}: the path's decay time 14 / (2 pi path_zeta path_resonance_hz) = {decay:.3g} s "
                             f"at the lowest values exceeds duration_s = {s.duration_s:g} s (raise them or the "
                             f"duration)")


def _check_lane_geometry(s: DatasetSpec) -> None:
    """Random geometry (one assembly per sample, `lanes`): not with faults, modulation or
    crowning (those are built on the group's nominal geometry), and the GMS of every
    corner must have the nominal's jump structure (a spur-like table with jumps, or a
    smooth one: the modal solver's plan holds it)."""
    keys = s.lane_geometry_keys
    if not keys:
        return
    if s.faults is not None:
        raise ValueError(f"{keys[0]}: random geometry with faults is not supported (the fault's GMS is built on "
                         f"the group's nominal geometry); give grid values")
    for k in MODULATION_KEYS:
        if getattr(s, k) is not None:
            raise ValueError(f"{keys[0]}: random geometry with {k} is not supported (the modulation is built on "
                             f"the group's nominal geometry); give grid values")
    grid = {k: getattr(s, k) for k in GEOMETRY_AXES}
    for p in s.presets:
        for geo in geometries({k: v for k, v in grid.items() if k not in keys}):
            nominal = dict(geo, **{k: _mid(grid[k]) for k in keys})
            n0 = jump_count(_train(p, nominal).stages[0])
            for corner in geometries(dict(grid, **{k: [v] for k, v in geo.items()})):
                st = _train(p, corner).stages[0]
                if st.geometry.crowning_um > 0:
                    raise ValueError(f"{keys[0]}: random geometry on a crowned stage is not supported "
                                     f"({_where(p, corner)})")
                if jump_count(st) != n0:
                    raise ValueError(f"{', '.join(keys)}: the GMS at {_where(p, corner)} has {jump_count(st)} jump cells, "
                                     f"the mid-range geometry's {n0} (the range spans spur-like and smooth mesh "
                                     f"stiffness); narrow the range or give grid values")


@functools.lru_cache(maxsize=256)
def jump_count(stage) -> int:
    """Jump cells of a stage's GMS over one mesh period (`gms_jump_cells` of the 512-point
    table the assembly uses): 0 for a smooth (helical) table."""
    from ..dynamics.modal import gms_jump_cells
    from ..mesh.gms import gms_cycle

    return len(gms_jump_cells(np.asarray(gms_cycle(stage.geometry, stage.gms, 512)[1])))


def _bounds_of(v) -> tuple:
    """Every value a grid takes, or a random axis' (smallest, largest)."""
    return v.bounds if isinstance(v, RandomAxis) else tuple(v)


# ---------------------------------------------------------------- output
def _plain(v):
    from .fault_axis import FaultEntry

    if isinstance(v, RandomAxis):
        return v.to_dict()
    if isinstance(v, tuple) and v and isinstance(v[0], FaultEntry):
        return [e.to_plain() for e in v]
    return list(v) if isinstance(v, tuple) else v


def _toml_value(v) -> str:
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, str):
        return json.dumps(v)
    return repr(v)
