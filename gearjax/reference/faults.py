"""gearjax's tooth faults against the group's spur model's five fault cases.

Usage: python -m gearjax.reference faults [--json] [--short] [--case NAME ...] [--ref-dir DIR]
       [--breakage-model beam|slices] [--through-contact bgu|kept|lost] [--fault-lookup preset|mesh]

The defaults are the reference's conventions (breakage `model=beam`, through face
`contact=bgu`, the displacement forces looked up by the preset's nominal phase); the other
values give gearjax's physical behaviour, one convention at a time (docs/faults.md).

Cases (tests/data/bgu-spur/README.md, "Replayable profile errors, single terms, and
faults"; the faulted tooth is the output gear's first), on the `bgu_spur_17_38` preset at
40 rps, 10 N m, ideal profiles, with the reference's fault definitions (`REFERENCE_FAULTS`):
- GMS over one gear revolution (the fault period, 38 mesh cycles) at the reference's
  points, against `<case>_gms_cycle.csv`: the worst relative difference where the healthy
  GMS matches the reference's within 5 % and no GMS jump (of either curve) lies within
  0.5 % of a mesh cycle (`gms_worst_rel_err`, `gms_worst_tau`), and the faulted interval
  (where the faulty GMS leaves the healthy one by more than 1 %): its start and length
  differences in mesh cycles (`interval_start_err`, `interval_length_err`);
- vibration: RMS of vrt / hrz and the kurtosis of vrt against the summaries (full) or the
  short copies (`--short`, 0.25 s), keys as `gearjax.reference.bgu`.

Alignment: gearjax keeps its signal from settle_s = 0.25 s = 170 meshes on; the reference's
record starts when its faulted tooth engages, so gearjax faults gear tooth 170 mod 38 = 18
in the simulations (tooth 0 in the GMS comparison, which starts at mesh 0).

The reference data is read from a folder (`--ref-dir`; default `../shared/reference/bgu-spur`
beside the source tree when present, else the source tree's `tests/data/bgu-spur`): an
installed wheel carries no reference data, so pass `--ref-dir` there.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from gearjax.signals import kurtosis

ROOT = Path(__file__).resolve().parents[2]       # the source tree (gearjax/reference/ is two levels down)
SHARED_REF = ROOT.parent / "shared" / "reference" / "bgu-spur"
TEST_REF = ROOT / "tests" / "data" / "bgu-spur"
PRESET = "bgu_spur_17_38"
SPEED_RPS, LOAD_NM, FS, SETTLE_S = 40.0, 10.0, 50_000.0, 0.25
FULL_S, SHORT_S, FS_REF = 0.95, 0.25, 258_400.0
FAULT_LOOKUPS = ("preset", "mesh")          # the nominal lookup (the reference's) or the physical one
BREAKAGE_MODELS = ("beam", "slices")        # the reference's, gearjax's default
THROUGH_CONTACTS = ("bgu", "kept", "lost")  # the reference's, gearjax's physical limits
CASES = ("s17_38_fault_tooth_breakage", "s17_38_fault_partial_face", "s17_38_fault_through_face",
         "s17_38_fault_missing_tooth", "s17_38_fault_tooth_destruction")
# The reference's fault definitions (its README), as gearjax fault specs (`parse_fault`).
REFERENCE_FAULTS = {
    "s17_38_fault_tooth_breakage": "breakage:wheel=gear,height_mm=5,extent_mm=12,tip_loss_mm=3,model=beam",
    "s17_38_fault_partial_face": "spall:wheel=gear,start=0.2,end=0.8,depth_coef=0.5,band_mm=0:2",
    "s17_38_fault_through_face": "through:wheel=gear,start=0.2,end=0.8,depth_coef=0.5,contact=bgu",
    "s17_38_fault_missing_tooth": "missing:wheel=gear",
    "s17_38_fault_tooth_destruction": "destruction:wheel=gear,start=0.21428571428571427,end=0.9285714285714286",
}


# The faulted interval: where the faulty GMS leaves the healthy one by more than this
# (relative). Any change (1e-6) by default; 1 % for the partial face fault, whose reference
# also changes the section of the whole tooth by under 0.4 % (its combined-section
# centroid; docs/faults.md), so only the spall's contact span is a fault feature there.
INTERVAL_THRESHOLD = {"s17_38_fault_partial_face": 0.01}


def fault_spec(case: str, breakage_model: str = "beam", through_contact: str = "bgu") -> str:
    """The fault spec string of a reference case (`REFERENCE_FAULTS`), the breakage's model
    and the through-face fault's contact replaced by the given ones (the defaults are the
    reference's conventions)."""
    if case not in REFERENCE_FAULTS:
        raise ValueError(f"case = {case!r} is not one of: {', '.join(CASES)}")
    if breakage_model not in BREAKAGE_MODELS:
        raise ValueError(f"breakage_model = {breakage_model!r} is not one of: {', '.join(BREAKAGE_MODELS)}")
    if through_contact not in THROUGH_CONTACTS:
        raise ValueError(f"through_contact = {through_contact!r} is not one of: {', '.join(THROUGH_CONTACTS)}")
    return (REFERENCE_FAULTS[case].replace("model=beam", f"model={breakage_model}")
            .replace("contact=bgu", f"contact={through_contact}"))


def reference_fault(case: str, tooth: int = 0, breakage_model: str = "beam", through_contact: str = "bgu"):
    """The gearjax fault of a reference case (`fault_spec`) on gear tooth `tooth`."""
    from gearjax.mesh.faults import parse_fault

    return parse_fault(fault_spec(case, breakage_model, through_contact) + f",tooth={tooth}")


def jump_mask(g, per_mesh, ratio=0.02):
    """(len(g),) bool: the samples near a jump of the curve g (a step over one sample >
    ratio of its value), widened by 0.5 % of a mesh cycle of per_mesh samples."""
    d = np.abs(np.diff(g, append=g[-1])) > ratio * np.maximum(np.abs(g), 1.0)
    w = max(1, int(round(0.005 * per_mesh)))
    idx = np.nonzero(d)[0]
    mask = np.zeros(g.size, bool)
    for i in idx:
        mask[max(0, i - w): i + w + 2] = True
    return mask


def gms_comparison(case: str, ref_dir: Path, reference_gms=None, breakage_model: str = "beam",
                   through_contact: str = "bgu") -> dict:
    """The faulty GMS at the reference's points against `<case>_gms_cycle.csv` (or the
    (n, 2) array reference_gms: gear rotation in revolutions, GMS [N/m]), with the healthy
    GMS of `s17_38_gms_one_mesh_cycle_tip_relief_on.csv` in ref_dir: the worst relative
    difference away from jumps, the compared fraction, and the faulted intervals (module
    docstring)."""
    from gearjax.mesh.faults import faulty_gms_at
    from gearjax.presets import get_preset, gms_options_for

    cfg, opts = get_preset(PRESET), gms_options_for(PRESET)
    path = ref_dir / f"{case}_gms_cycle.csv"
    g = np.loadtxt(path, delimiter=",") if reference_gms is None else reference_gms
    tau, G = g[:, 0] * cfg.teeth_pinion, g[:, 1]
    k, h, _ = (np.asarray(a) for a in faulty_gms_at(cfg, [reference_fault(case, 0, breakage_model, through_contact)],
                                                    tau, opts))
    one = np.loadtxt(ref_dir / "s17_38_gms_one_mesh_cycle_tip_relief_on.csv", delimiter=",", skiprows=1)[:, 1]
    per_mesh = one.size
    H = np.tile(one, cfg.teeth_gear)[: G.size]
    ok = (np.abs(h / H - 1) < 0.05) & ~jump_mask(H, per_mesh) & ~jump_mask(G, per_mesh) & ~jump_mask(k, per_mesh)
    err = np.abs(k - G) / H
    i = int(np.argmax(np.where(ok, err, -1)))

    def interval(x, ref, thr):
        j = np.nonzero(np.abs(x / ref - 1) > thr)[0]
        return (float(tau[j[0]]), float(tau[j[-1]])) if j.size else (None, None)
    thr = INTERVAL_THRESHOLD.get(case, 1e-6)
    a, b = interval(G, H, thr), interval(k, h, thr)
    return {"gms_worst_rel_err": float(err[i]), "gms_worst_tau": float(tau[i]),
            "gms_compared_fraction": float(np.mean(ok)), "interval_threshold": thr,
            "interval_ref": a, "interval": b,
            "interval_start_err": None if a[0] is None or b[0] is None else b[0] - a[0],
            "interval_length_err": None if a[0] is None or b[0] is None else (b[1] - b[0]) - (a[1] - a[0])}


def vibration(case: str, ref_dir: Path, short: bool, sims: dict | None = None, fault_lookup: str = "preset",
              breakage_model: str = "beam", through_contact: str = "bgu") -> dict:
    """RMS of vrt / hrz and the kurtosis of vrt of the faulted simulation against the
    reference's summary (full record, 0.95 s) or its short copy (short: 0.25 s): relative
    errors and both sides' values. sims: an optional dict that keeps the simulators built
    (keyed by case, duration and conventions) for a later call."""
    from gearjax.dynamics.simulate import Simulator
    from gearjax.presets import get_train

    if fault_lookup not in FAULT_LOOKUPS:
        raise ValueError(f"fault_lookup = {fault_lookup!r} is not one of: {', '.join(FAULT_LOOKUPS)}")
    dur = SHORT_S if short else FULL_S
    train = get_train(PRESET)
    if fault_lookup == "mesh":          # the physical lookup: the deviation moves with the tooth
        train = dataclasses.replace(train, stages=tuple(
            dataclasses.replace(st, deviations=dataclasses.replace(st.deviations, excitation_phase="mesh"))
            for st in train.stages))
    start = int(round(SETTLE_S * SPEED_RPS * train.stages[0].geometry.teeth_pinion))
    tooth = start % train.stages[0].geometry.teeth_gear
    key = (case, dur, fault_lookup, breakage_model, through_contact)
    sims = {} if sims is None else sims
    if key not in sims:
        sims[key] = Simulator(train, fs_hz=FS, duration_s=dur, settle_s=SETTLE_S,
                              channels=("vertical", "horizontal"),
                              faults=[reference_fault(case, tooth, breakage_model, through_contact)])
    y = np.asarray(sims[key].run(SPEED_RPS, LOAD_NM))
    if short:
        path = ref_dir / f"{case}_signal_short.f32"
        path = path if path.is_file() else ref_dir / f"{case}_signal.f32"
        sig = np.fromfile(path, "<f4").reshape(-1, 4).astype(float)
        sig = sig[: int(round(SHORT_S * FS_REF))]
        rv, rh, rk = float(np.std(sig[:, 0])), float(np.std(sig[:, 1])), kurtosis(sig[:, 0])
    else:
        s = {}
        for line in (ref_dir / f"{case}_summary.txt").read_text().splitlines():
            p = line.split()
            if len(p) == 2:
                s[p[0]] = float(p[1])
        rv, rh, rk = s["rms_vrt_g"], s["rms_hrz_g"], s["kurtosis_vrt"]
    v, hz, ku = float(np.std(y[0])), float(np.std(y[1])), kurtosis(y[0])
    return {"rms_vrt_rel_err": v / rv - 1, "rms_hrz_rel_err": hz / rh - 1, "kurtosis_rel_err": ku / rk - 1,
            "rms_vrt_g": v, "rms_hrz_g": hz, "kurtosis_vrt": ku, "ref_rms_vrt_g": rv, "ref_rms_hrz_g": rh,
            "ref_kurtosis_vrt": rk}


def run(cases=None, ref_dir: Path = TEST_REF, short: bool = True, gms_ref_dir: Path = None, vib: bool = True,
        fault_lookup: str = "preset", breakage_model: str = "beam", through_contact: str = "bgu") -> dict:
    """{case: entry} for the fault cases (default all, `CASES`): the fault spec, the GMS
    comparison where `<case>_gms_cycle.csv` is in gms_ref_dir (default ref_dir) and, with
    vib, the vibration comparison (`vibration`). ValueError for an unknown case."""
    out = {}
    sims = {}
    for case in cases or CASES:
        e = {"fault": fault_spec(case, breakage_model, through_contact)}
        gdir = Path(gms_ref_dir or ref_dir)
        if (gdir / f"{case}_gms_cycle.csv").is_file():
            e.update(gms_comparison(case, gdir, None, breakage_model, through_contact))
        if vib:
            e.update(vibration(case, Path(ref_dir), short, sims, fault_lookup, breakage_model, through_contact))
        out[case] = e
    return out


def default_ref_dir() -> Path:
    """../shared/reference/bgu-spur beside the source tree when present, else the source
    tree's tests/data/bgu-spur (ValueError when neither exists: an installed wheel)."""
    for d in (SHARED_REF, TEST_REF):
        if d.is_dir():
            return d
    raise ValueError(f"no reference data in {SHARED_REF} or {TEST_REF}: pass --ref-dir")


def main(argv=None) -> int:
    """The command line (module docstring): prints one line per case (to stderr with --json)
    and, with --json, one JSON object on stdout. Returns the exit status (2: bad input)."""
    ap = argparse.ArgumentParser(prog="python -m gearjax.reference faults", description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--short", action="store_true", help="0.25 s against the short copies")
    ap.add_argument("--no-vibration", action="store_true", help="GMS only")
    ap.add_argument("--case", action="append", default=None)
    ap.add_argument("--ref-dir", type=Path, default=None)
    ap.add_argument("--through-contact", default="bgu", choices=("bgu", "kept", "lost"),
                    help="contact of the through-face fault's recessed flank (default bgu: the reference's "
                         "convention; kept / lost: gearjax's physical limits)")
    ap.add_argument("--breakage-model", default="beam", choices=("beam", "slices"),
                    help="the breakage's model (default beam: the reference's; slices: gearjax's default)")
    ap.add_argument("--fault-lookup", default="preset", choices=("preset", "mesh"),
                    help="the phase the displacement forces are looked up by (default: the preset's, nominal; "
                         "mesh: the physical one)")
    a = ap.parse_args(argv)
    try:
        ref = a.ref_dir or default_ref_dir()
        res = run(a.case, ref, a.short, vib=not a.no_vibration, fault_lookup=a.fault_lookup,
                  breakage_model=a.breakage_model, through_contact=a.through_contact)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for name, e in res.items():
        line = f"{name:32s}"
        if "gms_worst_rel_err" in e:
            f = lambda v: "-" if v is None else f"{v:+.4f}"  # noqa: E731
            line += (f" GMS worst {100 * e['gms_worst_rel_err']:5.2f} % at tau {e['gms_worst_tau']:.4f};"
                     f" interval start {f(e['interval_start_err'])}, length {f(e['interval_length_err'])} meshes")
        if "rms_vrt_rel_err" in e:
            line += (f"; vrt {100 * e['rms_vrt_rel_err']:+.1f} %, hrz {100 * e['rms_hrz_rel_err']:+.1f} %,"
                     f" kurtosis {100 * e['kurtosis_rel_err']:+.1f} %")
        print(line, file=sys.stderr if a.json else sys.stdout)
    if a.json:
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
