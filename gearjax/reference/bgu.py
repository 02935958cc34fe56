"""gearjax against the group's public spur model: every reference case gearjax can express.

Usage: python -m gearjax.reference bgu [--json] [--short] [--draws N] [--conventions reference|physical]
                                        [--ref-dir DIR] [--case NAME ...]

Cases (names as in the reference files, `../shared/reference/bgu-spur/`, copies in
`tests/data/bgu-spur/`; README there), all on the `bgu_spur_17_38` preset at 40 rps, 10 N m:
- `s17_38_ideal`: no deviations;
- `s17_38_din7_seeds`: N random DIN7 draws (gearjax's own, seed 0) against the reference's
  seeds (their mean; the spread is reported too);
- `s17_38_din7_seed11`, `s17_38_slope9um`, `s17_38_form11um`: replays of the reference's own
  deviation matrices (`load_deviations` of its `_errs_in_um.csv` / `_errs_out_um.csv`).
- `s17_38_eccentricity20um`: 20 um eccentricity on both wheels, ideal profiles
  (`gearjax.mesh.modulation.Eccentricity`); always one full hunting cycle (0.95 s), as its
  extra keys compare the first shaft-order sidebands of the dominant mesh harmonics with
  the reference's whole-record spectrum (`tests/data/bgu-spur/<case>_orders.csv`, made by
  `tests/tools/make_test_data_modulation.py`, or the full record when present).
- the five fault cases `s17_38_fault_*` (one faulted tooth on the output gear, ideal
  profiles; `gearjax.reference.faults` has the fault definitions and extra keys: the faulty
  GMS over the hunting cycle pointwise and its faulted interval; docs/faults.md).

Per case (signed relative errors gearjax / reference - 1; null where not applicable):
rms_vrt_rel_err, rms_hrz_rel_err (RMS with the mean removed), kurtosis_rel_err (Pearson
kurtosis of vrt; gearjax samples at 50 kHz, the reference at 258.4 kHz, so peaks of
content above 25 kHz are sampled differently), gms_max_rel_err (the GMS maximum over the
mesh cycle against the summary's), force_rel_rms_diff (replays: RMS of the difference
between gearjax's error mesh force and the reference's 4th signal column, at the
reference's sample times, over the RMS of the reference's force with its mean removed).

Alignment (the README's conventions): the reference's kept record starts at a whole
hunting cycle, where pinion tooth 1 and gear tooth 1 (column 0 of each matrix) engage at
mesh count 0, and its error force is looked up by the nominal input angle. gearjax keeps
its signal from settle_s = 0.25 s = 170 whole meshes on, so the replays relabel the teeth
with `ToothDeviations.starting_at(170)`; its record then spans the same teeth as the
reference's.

By default the signals span one hunting cycle (0.95 s, 38 input revolutions, = the
reference's kept record) and compare with the summaries; `--short` simulates 0.25 s and
compares with the short copies (tests/test_replay.py asserts these numbers). The DIN7
seeds are full-record RMS values, so that case always simulates 0.95 s.
`--conventions physical` runs the deviation cases with gearjax's physical conventions
instead of the reference's (docs/excitation.md quantifies the difference).
Prints a table (to stderr with --json) and, with --json, one JSON object on stdout.
The reference data is read from `--ref-dir` (default `../shared/reference/bgu-spur` beside the
source tree when present, else the source tree's `tests/data/bgu-spur`; an installed wheel
carries none).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from gearjax.signals import kurtosis, order_spectrum

from . import faults as ref_faults

ROOT = Path(__file__).resolve().parents[2]       # the source tree (gearjax/reference/ is two levels down)
SHARED_REF = ROOT.parent / "shared" / "reference" / "bgu-spur"
TEST_REF = ROOT / "tests" / "data" / "bgu-spur"
PRESET = "bgu_spur_17_38"
SPEED_RPS, LOAD_NM = 40.0, 10.0
FS_REF = 258_400.0             # the reference's sampling rate [Hz]
FS = 50_000.0                  # gearjax's
SETTLE_S = 0.25                # 170 whole meshes at 40 rps x 17 teeth
FULL_S, SHORT_S = 0.95, 0.25   # one hunting cycle (38 input revolutions); the short copies
REPLAYS = ("s17_38_din7_seed11", "s17_38_slope9um", "s17_38_form11um")
ECCENTRICITY = "s17_38_eccentricity20um"
ECC_UM = 20.0
N_DOMINANT = 5                 # dominant mesh harmonics whose first sidebands are compared
FAULTS = ref_faults.CASES
NOT_EXPRESSIBLE = ()
SIDEBANDS = ("mesh", "in_lower", "in_upper", "out_lower", "out_upper")
KEYS = ("rms_vrt_rel_err", "rms_hrz_rel_err", "kurtosis_rel_err", "gms_max_rel_err", "force_rel_rms_diff")


def read_summary(ref_dir: Path, case: str) -> dict:
    """The numeric `key value` lines of `<case>_summary.txt`."""
    out = {}
    for line in (ref_dir / f"{case}_summary.txt").read_text().splitlines():
        parts = line.split()
        if len(parts) == 2:
            try:
                out[parts[0]] = float(parts[1])
            except ValueError:
                pass
    return out


def read_signal(ref_dir: Path, case: str, short: bool) -> np.ndarray:
    """(T, 3 or 4) float64: vrt [g], hrz [g], speed [rps](, error mesh force [N]); the full
    record when available and not short, else the 0.25 s short copy."""
    n_col = 3 if case.endswith("_ideal") else 4
    full, part = ref_dir / f"{case}_signal.f32", ref_dir / f"{case}_signal_short.f32"
    if short:
        path = part if part.is_file() else full
    else:
        path = full if full.is_file() else part
    x = np.fromfile(path, "<f4").reshape(-1, n_col).astype(np.float64)
    return x[: int(round(SHORT_S * FS_REF))] if short else x


def order_table(x, z_p: int = 17, z_g: int = 38, n_harm: int = 20) -> np.ndarray:
    """(n_harm, 5) 0-peak amplitudes of a record of exactly one hunting cycle (z_g input
    revolutions) at mesh harmonic h and its first sidebands of the input and output shaft
    (columns `SIDEBANDS`): `gearjax.signals.order_spectrum` (rectangular window, mean
    removed) of the record, whose bins are 1 / z_g input orders, so every one is on a bin."""
    x = np.asarray(x, np.float64)
    if x.size % z_g:
        raise ValueError(f"x has {x.size} samples, not a whole number of {z_g} input revolutions")
    _, amp = order_spectrum(x, x.size // z_g)
    h = np.arange(1, n_harm + 1)[:, None]
    return amp[h * z_p * z_g + np.array([0, -z_g, z_g, -z_p, z_p])[None, :]]


def reference_orders(ref_dir: Path, case: str) -> np.ndarray:
    """The reference's `order_table` of vrt: from its full record when present, else from
    `<case>_orders.csv` (in ref_dir or tests/data/bgu-spur)."""
    full = ref_dir / f"{case}_signal.f32"
    if full.is_file():
        return order_table(np.fromfile(full, "<f4").reshape(-1, 4)[:, 0])
    for d in (ref_dir, TEST_REF):
        p = d / f"{case}_orders.csv"
        if p.is_file():
            return np.loadtxt(p, delimiter=",", skiprows=1)[:, 2:7]
    raise ValueError(f"no reference orders for {case} in {ref_dir} (run tests/tools/make_test_data_modulation.py)")


def rel(a, b):
    """a / b - 1 as a float (None where either is None)."""
    return None if a is None or b is None else float(a) / float(b) - 1.0


class Comparison:
    """Runs the cases (simulators built once per duration): `run(cases)` for all or some,
    or one case by its method (`ideal`, `din7_seeds`, `replay`, `eccentricity`, `fault`).
    ref_dir: the reference folder; short: 0.25 s against the short copies; draws: the DIN7
    draws; conventions: "reference" (the preset's deviation conventions) or "physical"."""

    def __init__(self, ref_dir: Path = TEST_REF, short: bool = False, draws: int = 10,
                 conventions: str = "reference"):
        from gearjax.mesh.deviations import DeviationConventions
        from gearjax.presets import deviation_conventions_for
        from gearjax.presets import get_preset, get_train, gms_options_for

        if conventions not in ("reference", "physical"):
            raise ValueError(f"conventions = {conventions!r} is not one of: reference, physical")
        self.ref_dir = Path(ref_dir)
        self.short = bool(short)
        self.draws = int(draws)
        self.conventions_name = conventions
        self.conventions = (deviation_conventions_for(PRESET) if conventions == "reference"
                            else DeviationConventions())
        self.cfg = get_preset(PRESET)
        self.opts = gms_options_for(PRESET)
        self.train = get_train(PRESET)
        self.start_mesh = int(round(SETTLE_S * SPEED_RPS * self.cfg.teeth_pinion))
        assert abs(self.start_mesh - SETTLE_S * SPEED_RPS * self.cfg.teeth_pinion) < 1e-9
        self._sims = {}
        self._gms_max = None

    def simulator(self, duration_s: float):
        """The vrt / hrz `Simulator` of a duration (built once)."""
        from gearjax.dynamics.simulate import Simulator

        if duration_s not in self._sims:
            self._sims[duration_s] = Simulator(self.train, fs_hz=FS, duration_s=duration_s, settle_s=SETTLE_S,
                                               channels=("vertical", "horizontal"))
        return self._sims[duration_s]

    @property
    def duration_s(self) -> float:
        """The simulated duration of the non-DIN7 cases [s]."""
        return SHORT_S if self.short else FULL_S

    def gms_max(self) -> float:
        """The healthy GMS maximum over the mesh cycle [N/m] (computed once)."""
        if self._gms_max is None:
            from gearjax.mesh.gms import gms_cycle

            self._gms_max = float(np.max(np.asarray(gms_cycle(self.cfg, self.opts, 4096)[1])))
        return self._gms_max

    def _reference_rms(self, case: str, sig: np.ndarray) -> tuple[float, float, float]:
        if self.short:
            return float(np.std(sig[:, 0])), float(np.std(sig[:, 1])), kurtosis(sig[:, 0])
        s = read_summary(self.ref_dir, case)
        # the ideal summary has no kurtosis; its signal repeats every mesh, so the short copy's holds
        kurt = s["kurtosis_vrt"] if "kurtosis_vrt" in s else kurtosis(sig[:, 0])
        return s["rms_vrt_g"], s["rms_hrz_g"], kurt

    def _entry(self, case: str, y: np.ndarray, sig: np.ndarray, force_diff=None) -> dict:
        rv, rh, rk = self._reference_rms(case, sig)
        s = read_summary(self.ref_dir, case)
        return {"rms_vrt_rel_err": rel(np.std(y[0]), rv), "rms_hrz_rel_err": rel(np.std(y[1]), rh),
                "kurtosis_rel_err": rel(kurtosis(y[0]), rk),
                "gms_max_rel_err": rel(self.gms_max(), s.get("gms_max_N_per_m")),
                "force_rel_rms_diff": force_diff,
                "rms_vrt_g": float(np.std(y[0])), "rms_hrz_g": float(np.std(y[1])),
                "ref_rms_vrt_g": rv, "ref_rms_hrz_g": rh}

    # ------------------------------------------------------------------ cases
    def ideal(self) -> dict:
        """`s17_38_ideal`: no deviations."""
        case = "s17_38_ideal"
        sim = self.simulator(self.duration_s)
        y = np.asarray(sim.run(SPEED_RPS, LOAD_NM))
        return self._entry(case, y, read_signal(self.ref_dir, case, self.short))

    def replay_deviations(self, case: str):
        """The reference's deviation matrices of a replay case (`load_deviations`)."""
        from gearjax.mesh.deviations import load_deviations

        return load_deviations(self.ref_dir / f"{case}_errs_in_um.csv", geometry=self.cfg)

    def replay_force(self, case: str, sig: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(gearjax, reference) error mesh force [N] at the reference's sample times of
        `sig` (nominal mesh phase k z_p n_in / fs_ref: exactly k / 380 here)."""
        import jax.numpy as jnp

        from gearjax.mesh.excitation import deviation_excitation

        exc = deviation_excitation(self.cfg, self.replay_deviations(case), self.opts, self.conventions)
        per_mesh = FS_REF / (SPEED_RPS * self.cfg.teeth_pinion)            # 380 samples per mesh
        tau = np.arange(sig.shape[0]) / per_mesh
        return np.asarray(exc.force(jnp.asarray(tau))), sig[:, 3]

    def replay(self, case: str) -> dict:
        """A replay case (`REPLAYS`): the reference's own deviations, its error force compared
        too (force_rel_rms_diff)."""
        from gearjax.mesh.excitation import deviation_excitation

        sig = read_signal(self.ref_dir, case, self.short)
        f_gj, f_ref = self.replay_force(case, sig)
        force_diff = float(np.sqrt(np.mean((f_gj - f_ref) ** 2)) / np.std(f_ref))
        dev = self.replay_deviations(case).starting_at(self.start_mesh)
        exc = deviation_excitation(self.cfg, dev, self.opts, self.conventions)
        y = np.asarray(self.simulator(self.duration_s).run(SPEED_RPS, LOAD_NM, (exc,)))
        return self._entry(case, y, sig, force_diff)

    def eccentricity(self) -> dict:
        """20 um on both wheels over one hunting cycle: RMS against the summary (full) or the
        short copy's first 0.25 s (--short), sidebands against the whole-record spectrum."""
        from gearjax.dynamics.modulated import modulated_excitations
        from gearjax.mesh.modulation import Eccentricity

        case = ECCENTRICITY
        sim = self.simulator(FULL_S)
        exc = modulated_excitations(sim, 1, eccentricity=Eccentricity.both(ECC_UM), load_nm=LOAD_NM)
        y = np.asarray(sim.run_batch(np.array([SPEED_RPS]), np.array([LOAD_NM]), exc))[0]
        sig = read_signal(self.ref_dir, case, self.short)
        yk = y[:, : int(round(SHORT_S * FS))] if self.short else y
        entry = self._entry(case, yk, sig)
        ref = reference_orders(self.ref_dir, case)
        got = order_table(y[0])
        dom = [int(i) for i in np.argsort(-ref[:, 0])[:N_DOMINANT]]
        rows = []
        for i in sorted(dom):
            for j, name in enumerate(SIDEBANDS[1:], 1):
                rows.append({"harmonic": i + 1, "sideband": name, "gearjax_g": float(got[i, j]),
                             "reference_g": float(ref[i, j]), "rel_err": float(got[i, j] / ref[i, j] - 1.0)})
        entry.update({"sidebands": rows, "dominant_harmonics": [i + 1 for i in sorted(dom)],
                      "sideband_max_abs_rel_err": max(abs(r["rel_err"]) for r in rows),
                      "eccentricity_um": ECC_UM})
        return entry

    def fault(self, case: str) -> dict:
        """A fault case (`gearjax.reference.faults`): RMS / kurtosis as the other cases,
        gms_max_rel_err of the faulty GMS over the fault period against the summary's, and
        the faulty GMS's pointwise and interval comparison against `<case>_gms_cycle.csv`."""
        from gearjax.mesh.faults import faulty_gms

        cf = ref_faults
        v = cf.vibration(case, self.ref_dir, self.short, {})
        k = np.asarray(faulty_gms(self.cfg, [cf.reference_fault(case)], self.opts, 1178).gms)
        s = read_summary(self.ref_dir, case)
        entry = {"rms_vrt_rel_err": v["rms_vrt_rel_err"], "rms_hrz_rel_err": v["rms_hrz_rel_err"],
                 "kurtosis_rel_err": v["kurtosis_rel_err"], "gms_max_rel_err": rel(k.max(), s.get("gms_max_N_per_m")),
                 "force_rel_rms_diff": None, "rms_vrt_g": v["rms_vrt_g"], "rms_hrz_g": v["rms_hrz_g"],
                 "ref_rms_vrt_g": v["ref_rms_vrt_g"], "ref_rms_hrz_g": v["ref_rms_hrz_g"],
                 "fault": cf.REFERENCE_FAULTS[case],
                 "gms_min_N_per_m": float(k.min()), "ref_gms_min_N_per_m": s.get("gms_min_N_per_m"),
                 "gms_mean_rel_err": rel(k.mean(), s.get("gms_mean_N_per_m"))}
        if (self.ref_dir / f"{case}_gms_cycle.csv").is_file():
            entry.update(cf.gms_comparison(case, self.ref_dir))
        return entry

    def din7_draws(self, draws=None, conventions=None) -> np.ndarray:
        """(draws, 2) full-record RMS [g] (vrt, hrz) of gearjax's DIN7 draws, seed 0."""
        from gearjax.mesh.deviations import ProfileErrorSpec

        spec = ProfileErrorSpec(grade=7, conventions=self.conventions if conventions is None else conventions)
        r = self.simulator(FULL_S).simulate(SPEED_RPS, LOAD_NM, spec=spec, seed=0,
                                             draws=self.draws if draws is None else draws)
        return np.stack([np.std(r.channels["vertical"], axis=-1), np.std(r.channels["horizontal"], axis=-1)], -1)

    def din7_seeds(self) -> dict:
        """`s17_38_din7_seeds`: the mean RMS of gearjax's DIN7 draws against the mean of the
        reference's seeds, and both spreads."""
        seeds = np.loadtxt(self.ref_dir / "s17_38_din7_seeds.csv", delimiter=",", skiprows=1)
        ref_v, ref_h = seeds[:, 1], seeds[:, 2]
        v = self.din7_draws()
        cv = float(np.std(v[:, 0], ddof=1) / np.mean(v[:, 0])) if len(v) > 1 else None
        ref_cv = float(np.std(ref_v, ddof=1) / np.mean(ref_v))
        return {"rms_vrt_rel_err": rel(np.mean(v[:, 0]), np.mean(ref_v)),
                "rms_hrz_rel_err": rel(np.mean(v[:, 1]), np.mean(ref_h)),
                "kurtosis_rel_err": None, "gms_max_rel_err": None, "force_rel_rms_diff": None,
                "draws": int(len(v)), "rms_vrt_g": [float(x) for x in v[:, 0]],
                "mean_vrt_g": float(np.mean(v[:, 0])), "ref_mean_vrt_g": float(np.mean(ref_v)),
                "ref_seed_range_vrt_g": [float(ref_v.min()), float(ref_v.max())],
                "inside_seed_range": bool(ref_v.min() <= np.mean(v[:, 0]) <= ref_v.max()),
                "cv_vrt": cv, "ref_cv_vrt": ref_cv, "cv_ratio": None if cv is None else cv / ref_cv}

    def run(self, cases=None) -> dict:
        """{"cases": {case: entry}, "not_expressible", "settings"} for the cases (default all).
        ValueError for a case gearjax cannot express."""
        todo = ["s17_38_ideal", "s17_38_din7_seeds", *REPLAYS, ECCENTRICITY, *FAULTS] if cases is None else list(cases)
        out = {}
        for case in todo:
            if case == "s17_38_ideal":
                out[case] = self.ideal()
            elif case == "s17_38_din7_seeds":
                out[case] = self.din7_seeds()
            elif case in REPLAYS:
                out[case] = self.replay(case)
            elif case == ECCENTRICITY:
                out[case] = self.eccentricity()
            elif case in FAULTS:
                out[case] = self.fault(case)
            else:
                raise ValueError(f"case = {case!r} is not one gearjax can express; valid: "
                                 f"s17_38_ideal, s17_38_din7_seeds, {', '.join(REPLAYS)}, {ECCENTRICITY}, "
                                 f"{', '.join(FAULTS)}")
        return {"cases": out, "not_expressible": list(NOT_EXPRESSIBLE),
                "settings": {"preset": PRESET, "speed_rps": SPEED_RPS, "load_nm": LOAD_NM, "fs_hz": FS,
                             "duration_s": self.duration_s, "settle_s": SETTLE_S, "short": self.short,
                             "draws": self.draws, "conventions": self.conventions_name}}


def table(result: dict) -> str:
    """The printed table of a `Comparison.run` result: the KEYS in % per case."""
    def f(v):
        return "     -" if v is None else f"{100 * v:+6.2f}"

    lines = [f"{'case':24s} {'vrt %':>7s} {'hrz %':>7s} {'kurt %':>7s} {'gmsmax%':>7s} {'force%':>7s}"]
    for name, e in result["cases"].items():
        lines.append(f"{name:24s} " + " ".join(f"{f(e[k]):>7s}" for k in KEYS))
        if "mean_vrt_g" in e:
            lines.append(f"{'':24s} DIN7 mean {e['mean_vrt_g']:.1f} g over {e['draws']} draws (reference "
                         f"{e['ref_mean_vrt_g']:.1f}, seeds {e['ref_seed_range_vrt_g'][0]:.1f}-"
                         f"{e['ref_seed_range_vrt_g'][1]:.1f}); CV {100 * (e['cv_vrt'] or math.nan):.2f} % "
                         f"(reference {100 * e['ref_cv_vrt']:.2f} %)")
        if "sidebands" in e:
            lines.append(f"{'':24s} first shaft-order sidebands of mesh harmonics {e['dominant_harmonics']}: "
                         f"worst {100 * e['sideband_max_abs_rel_err']:.1f} %")
    if result["not_expressible"]:
        lines.append("not yet expressible: " + ", ".join(result["not_expressible"]))
    return "\n".join(lines)


def default_ref_dir() -> Path:
    """../shared/reference/bgu-spur beside the source tree when it holds the summaries, else
    the source tree's tests/data/bgu-spur (ValueError when neither exists: an installed wheel)."""
    if (SHARED_REF / "s17_38_ideal_summary.txt").is_file():
        return SHARED_REF
    if TEST_REF.is_dir():
        return TEST_REF
    raise ValueError(f"no reference data in {SHARED_REF} or {TEST_REF}: pass --ref-dir")


def main(argv=None) -> int:
    """The command line (module docstring). Returns the exit status (2: bad input)."""
    ap = argparse.ArgumentParser(prog="python -m gearjax.reference bgu", description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object on stdout (table to stderr)")
    ap.add_argument("--short", action="store_true", help="0.25 s against the short copies")
    ap.add_argument("--draws", type=int, default=10, help="DIN7 draws (default 10)")
    ap.add_argument("--conventions", default="reference", choices=("reference", "physical"))
    ap.add_argument("--ref-dir", type=Path, default=None,
                    help="reference folder (default ../shared/reference/bgu-spur if present, else tests/data/bgu-spur)")
    ap.add_argument("--case", action="append", default=None, help="run only this case (repeatable)")
    a = ap.parse_args(argv)
    if a.draws < 1:
        print(f"error: --draws {a.draws} is outside its valid range [1, inf)", file=sys.stderr)
        return 2
    try:
        ref_dir = a.ref_dir or default_ref_dir()
        res = Comparison(ref_dir, a.short, a.draws, a.conventions).run(a.case)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if a.json:
        print(table(res), file=sys.stderr)
        print(json.dumps(res))
    else:
        print(table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
