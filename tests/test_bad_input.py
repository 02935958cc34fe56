"""The bad-input sweep (issue 12): every case is refused before any work with exit 2 and
one line naming the parameter, no traceback, and no file left behind; numeric scalars of
Python, NumPy and JAX are accepted as numbers."""
import os

import numpy as np
import pytest

import jax.numpy as jnp
from gearjax import GearPairConfig, ProfileErrorSpec, RigConfig, Simulator, get_train
from gearjax.cli.app import main
from gearjax.mesh.stiffness import GMSOptions, PaperGMS
from gearjax.mesh.tolerances import profile_tolerances

# (argv, the word the message must contain); {tmp} is a fresh empty folder, {file} a file in it
CLI_CASES = [
    # simulate: ranges, combinations, silent acceptance
    (["simulate", "--speed-rps", "-40"], "speed_rps"),
    (["simulate", "--speed-rps", "0"], "speed_rps"),
    (["simulate", "--load-nm", "-1"], "load_nm"),
    (["simulate", "--duration-s", "0"], "duration_s"),
    (["simulate", "--duration-s", "1e6"], "duration_s"),
    (["simulate", "--fs", "-5"], "fs_hz"),
    (["simulate", "--fs", "1e12"], "fs_hz"),
    (["simulate", "--fs", "1000"], "fs_hz"),
    (["simulate", "--settle-s", "1e6"], "settle_s"),
    (["simulate", "--settle-s", "-1"], "settle_s"),
    (["simulate", "--zeta", "1.5"], "zeta"),
    (["simulate", "--zeta", "-0.1"], "zeta"),
    (["simulate", "--draws", "0"], "draws"),
    (["simulate", "--draws", "1000000000"], "draws"),
    (["simulate", "--seed", "-1"], "seed"),
    (["simulate", "--seed", "99999999999"], "seed"),
    (["simulate", "--grade", "13"], "grade"),
    (["simulate", "--grade", "0", "--source", "iso1328-2013"], "grade"),
    (["simulate", "--source", "nonsense"], "source"),
    (["simulate", "--grade", "0", "--source", "nonsense"], "source"),
    (["simulate", "--preset", "nope"], "preset"),
    (["simulate", "--load-label", "High"], "--load-label"),
    (["simulate", "--speed-profile", "ramp:10:2000"], "end_rps"),
    (["simulate", "--speed-profile", "ramp:10:40", "--fs", "4000"], "fs_hz"),
    (["simulate", "--speed-profile", "warp:9"], "--speed-profile"),
    (["simulate", "--speed-fluct-pct", "30"], "--speed-fluct-pct"),
    (["simulate", "--load-fluct-pct", "150", "--load-fluct-hz", "5"], "--load-fluct-pct"),
    (["simulate", "--load-fluct-hz", "5"], "--load-fluct-pct"),
    (["simulate", "--channels", "vertical,tacho"], "channels"),
    (["simulate", "--channels", "vertical,tach", "--tach-ppr", "0"], "--tach-ppr"),
    (["simulate", "--params", "{file}", "--grade", "7"], "--grade"),
    (["simulate", "--params", "{file}", "--zeta", "0.1"], "--zeta"),
    (["simulate", "--params", "{file}", "--duration-s", "1"], "--duration-s"),
    (["simulate", "--params", "{file}", "--fs", "40000"], "--fs"),
    (["simulate", "--params", "{file}", "--contact-loss"], "--contact-loss"),
    (["simulate", "--params", "{file}", "--face-width-mm", "10"], "--face-width-mm"),
    (["simulate", "--params", "{tmp}/absent.json"], "--params"),
    (["simulate", "--out", "{tmp}/missing/s.npz"], "--out"),
    (["simulate", "--out", "{tmp}"], "--out"),
    (["simulate", "--plot", "{tmp}/missing/s.png"], "--plot"),
    (["simulate", "--teeth-pinion", "5"], "teeth_pinion"),
    (["simulate", "--helix-angle-deg", "60"], "helix_angle_deg"),
    (["simulate", "--crowning-um", "-3"], "crowning_um"),
    (["simulate", "--stage", "1"], "stage"),
    # gms / info / errors / tolerances
    (["gms", "--mode", "exact"], "mode"),
    (["gms", "--slice-width-um", "15"], "slice_width_um"),
    (["gms", "--mode", "paper", "--slice-width-um", "0"], "slice_width_um"),
    (["gms", "--mode", "paper", "--slice-width-um", "0.01"], "slice_width_um"),
    (["gms", "--mode", "paper", "--slice-width-um", "30000"], "slice_width_um"),
    (["gms", "--n-points", "3"], "n_points"),
    (["gms", "--out", "{tmp}"], "--out"),
    (["gms", "--out", "{tmp}/missing/g.csv"], "--out"),
    (["gms", "--plot", "{tmp}/missing/g.png"], "--plot"),
    (["gms", "--load-nm", "10"], "--load-nm"),
    (["gms", "--crowning-um", "5"], "load_nm"),
    (["gms", "--face-width-mm", "0"], "face_width_mm"),
    (["gms", "--module-mm", "-1"], "module_mm"),
    (["gms", "--teeth-pinion", "4"], "teeth_pinion"),
    (["gms", "--helix-angle-deg", "50"], "helix_angle_deg"),
    (["gms", "--preset", "nope"], "preset"),
    (["gms", "--stage", "1"], "stage"),
    (["gms", "--bogus", "1"], "--bogus"),                     # an unknown option (typer's parser)
    (["info", "--pressure-angle-deg", "nan"], "pressure_angle_deg"),
    (["info", "--pressure-angle-deg", "50"], "pressure_angle_deg"),
    (["info", "--teeth-pinion", "6"], "bore_radius_mm"),
    (["info", "--bore-radius-mm", "0"], "bore_radius_mm"),
    (["info", "--teeth-gear", "abc"], "--teeth-gear"),        # not an integer (typer's parser)
    (["info", "--preset", "phm09_helical", "--stage", "2"], "stage"),
    (["errors", "--seed", "-1"], "seed"),
    (["errors", "--grade", "13"], "grade"),
    (["errors", "--source", "x"], "source"),
    (["errors", "--plot", "{tmp}/missing/e.png"], "--plot"),
    (["errors", "--n-per-mesh", "0"], "n_per_mesh"),
    (["tolerances", "--", "7", "-3", "54"], "module_mm"),
    (["tolerances", "7", "3", "0"], "diameter_mm"),
    (["tolerances", "0", "3", "54", "--source", "iso1328-2013"], "grade"),
    (["tolerances", "7", "3", "54", "--helix-angle-deg", "95"], "helix_angle_deg"),
    # analyze / demo
    (["analyze", "{tmp}/missing.zip"], "FILE"),
    (["analyze", "{file}"], "FILE"),
    (["analyze", "{npz_no_speed}"], "speed_rps"),
    (["analyze", "{garbage_npz}"], "FILE"),
    (["analyze", "{dat}"], "unknown format"),
    (["demo", "--preset", "nope"], "preset"),
    (["demo", "--out", "{file}"], "--out"),
]


def _fill(args, tmp_path):
    files = {"file": tmp_path / "f.txt", "npz_no_speed": tmp_path / "a.npz", "garbage_npz": tmp_path / "g.npz",
             "dat": tmp_path / "x.dat"}
    files["file"].write_text("not json\n")
    files["dat"].write_text("1 2 3\n")
    np.savez(files["npz_no_speed"], t=np.arange(4.0), meta='{"fs_hz": 1000.0}', vertical=np.zeros((1, 4)))
    files["garbage_npz"].write_bytes(b"PK\x03\x04 garbage")
    subs = {"tmp": str(tmp_path), **{k: str(v) for k, v in files.items()}}
    return [a.format(**subs) for a in args], set(tmp_path.iterdir())


@pytest.mark.parametrize("args, word", CLI_CASES, ids=[" ".join(a) for a, _ in CLI_CASES])
def test_cli_refuses_with_one_line(args, word, tmp_path, capsys):
    argv, before = _fill(args, tmp_path)
    assert main(argv) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), cap.err
    assert word in lines[0], lines[0]
    assert "Traceback" not in cap.err and "np.float64" not in lines[0]
    assert set(tmp_path.rglob("*")) == before, "a file was left behind"


API_CASES = [
    (lambda: GearPairConfig(teeth_pinion=5), "teeth_pinion"),
    (lambda: GearPairConfig(teeth_pinion=20.5), "teeth_pinion"),
    (lambda: GearPairConfig(module_mm=float("nan")), "module_mm"),
    (lambda: GearPairConfig(tip_relief="yes"), "tip_relief"),
    (lambda: GearPairConfig(inertia_formula="x"), "inertia_formula"),
    (lambda: GearPairConfig(mass_pinion_kg=-1.0), "mass_pinion_kg"),
    (lambda: RigConfig(zeta=1.0), "zeta"),
    (lambda: RigConfig(damping_frame="relative"), "damping_frame"),
    (lambda: RigConfig(bearing_stiffness_n_per_m=0.0), "bearing_stiffness_n_per_m"),
    (lambda: Simulator("khk", fs_hz=5e4, duration_s=0.1), "train"),
    (lambda: Simulator(get_train("khk"), fs_hz=5e4, duration_s=0.1, channels=[]), "channels"),
    (lambda: Simulator(get_train("khk"), fs_hz=5e4, duration_s=0.1, channels=["vibe"]), "channels"),
    (lambda: Simulator(get_train("khk"), fs_hz=5e4, duration_s=0.1, phase="x"), "phase"),
    (lambda: Simulator(get_train("khk"), fs_hz=5e4, duration_s=0.1, adjoint="forward"), "adjoint"),
    (lambda: Simulator(get_train("khk"), fs_hz=5e4, duration_s=1e-5), "duration_s"),
    (lambda: ProfileErrorSpec(grade=0, source="iso1328-2013"), "grade"),
    (lambda: ProfileErrorSpec(source="x"), "source"),
    (lambda: PaperGMS(slice_width_um=-1.0), "slice_width_um"),
    (lambda: GMSOptions(n_table=2), "n_table"),
    (lambda: profile_tolerances(7, 3.0, 54.0, "iso1328-2013", helix_angle_deg=50.0), "helix_angle_deg"),
    (lambda: get_train("khk", stage=3), "stage"),
    (lambda: Simulator(get_train("khk"), fs_hz=5e4, duration_s=0.1, tach_pulses_per_rev=0), "tach_pulses_per_rev"),
]


@pytest.mark.parametrize("make, word", API_CASES, ids=[w + str(i) for i, (_, w) in enumerate(API_CASES)])
def test_api_refuses_naming_the_parameter(make, word):
    with pytest.raises(ValueError, match=word) as e:
        make()
    assert "np.float64" not in str(e.value)


@pytest.fixture(scope="module")
def small_sim():
    """A Simulator built from NumPy scalars (one per module: its construction is the cost)."""
    return Simulator(get_train("bgu_spur_17_38"), fs_hz=np.float32(20_000.0), duration_s=np.float64(0.01),
                     settle_s=0.0, channels=("vertical",))


def test_numpy_and_jax_scalars_are_numbers(small_sim):
    a = GearPairConfig(module_mm=np.float32(2.0), teeth_pinion=np.int64(20), face_width_mm=jnp.asarray(20.0))
    b = GearPairConfig(module_mm=2.0, teeth_pinion=20, face_width_mm=20.0)
    assert a.summary() == b.summary()
    assert profile_tolerances(np.int32(7), np.float64(3.0), jnp.asarray(54.0)) == profile_tolerances(7, 3.0, 54.0)
    assert small_sim.fs_hz == 20_000.0 and small_sim.n_out == 200
    assert small_sim.check_operating_point(np.float32(40.0), jnp.asarray(10.0)) == (40.0, 10.0)


# ---------------------------------------------------------------- issue 40, cases 5-14
# Each refused before any work (milliseconds): exit 2, one line naming the option, no file
# written and every input byte for byte as it was. {name} is a file of _inputs below.
ISSUE40_CASES = [
    # 5: an output that is an input (by path, by hard link = inode, by symbolic link)
    (["simulate", "--deviations", "{dev}", "--out", "{dev}"], ("--out", "--deviations", "input")),
    (["simulate", "--deviations", "{dev}", "--out", "{dev_hardlink}"], ("--out", "--deviations", "input")),
    (["simulate", "--deviations", "{dev}", "--out", "{dev_symlink}"], ("--out", "--deviations", "input")),
    (["simulate", "--speed-profile", "table:{table}", "--plot", "{table}"], ("--plot", "--speed-profile")),
    (["simulate", "--params", "{fit}", "--out", "{fit}"], ("--out", "--params")),
    (["calibrate", "--measured", "{measured}", "--out", "{measured}"], ("--out", "--measured")),
    (["analyze", "{signals}", "--plot", "{signals}"], ("--plot", "FILE")),
    (["dataset", "--spec", "{spec}", "--out", "{spec}"], ("--out", "--spec")),
    # 6: two outputs on one file (new or existing)
    (["simulate", "--out", "{tmp}/same.png", "--plot", "{tmp}/same.png"], ("--plot", "--out", "own file")),
    (["simulate", "--out", "{signals}", "--plot", "{signals}"], ("--plot", "--out", "own file")),
    (["gms", "--out", "{tmp}/g.csv", "--plot", "{tmp}/g.csv"], ("--plot", "--out")),
    (["calibrate", "--measured", "{measured}", "--out", "{tmp}/f.json", "--plot", "{tmp}/f.json"], ("--plot", "--out")),
    # 7: an output folder that cannot be written, found before the simulation
    (["simulate", "--out", "/proc/x.npz"], ("--out", "cannot write in folder /proc")),
    (["simulate", "--plot", "/proc/x.png"], ("--plot", "cannot write")),
    (["gms", "--out", "/proc/g.csv"], ("--out", "cannot write")),
    (["calibrate", "--measured", "{measured}", "--out", "/proc/f.json"], ("--out", "cannot write")),
    (["demo", "--out", "/proc/demo"], ("--out", "cannot write")),
    (["errors", "--plot", "/proc/e.png"], ("--plot", "cannot write")),
    # 8: unreadable --deviations
    (["simulate", "--deviations", "{notzip}"], ("--deviations", "not an .npz file")),
    (["simulate", "--deviations", "{truncated}"], ("--deviations", "not an .npz file")),
    (["simulate", "--deviations", "{empty_npz}"], ("--deviations", "empty")),
    (["simulate", "--deviations", "{tmp}"], ("--deviations", "not a file")),
    (["simulate", "--deviations", "{empty_csv}"], ("--deviations", "empty")),
    # 9: the chain's decay time against the record, at parse time
    (["simulate", "--chain-resonance", "100,0.001,1"], ("--chain-resonance 100,0.001,1", "zeta = 0.001",
                                                        "decay time")),
    # 10: unreadable --measured
    (["calibrate", "--measured", "{empty_csv}", "--out", "{tmp}/f.json"], ("--measured", "empty")),
    (["calibrate", "--measured", "{blank_csv}", "--out", "{tmp}/f.json"], ("--measured", "no columns")),
    (["calibrate", "--measured", "{bad_csv}", "--out", "{tmp}/f.json"], ("--measured", "missing column")),
    # 11: a key given twice in a fault spec
    (["simulate", "--fault", "missing:tooth=1,tooth=2"], ("--fault", "'tooth' is given twice")),
    (["gms", "--fault", "spall:band_mm=0:2,depth_um=5,band_mm=1:3"], ("--fault", "'band_mm' is given twice")),
    # 12: options that need another
    (["simulate", "--speed-fluct-bw-hz", "50"], ("--speed-fluct-bw-hz needs --speed-fluct-pct",)),
    (["simulate", "--load-fluct-bw-hz", "5"], ("--load-fluct-bw-hz needs --load-fluct-pct",)),
    (["simulate", "--load-fluct-pct", "10", "--load-fluct-hz", "3", "--load-fluct-bw-hz", "5"],
     ("--load-fluct-bw-hz", "random load")),
    (["simulate", "--channels", "vertical", "--tach-ppr", "7"], ("--tach-ppr needs a tach channel",)),
    (["simulate", "--params", "{fit}", "--tach-ppr", "7"], ("--tach-ppr", "--params")),
    # 14a: the tooth range of the wheel
    (["simulate", "--fault", "missing:tooth=-1"], ("--fault", "tooth = -1", "[0, 39]", "the gear has 40 teeth")),
    (["gms", "--preset", "bgu_spur_17_38", "--fault", "missing:wheel=pinion,tooth=17"],
     ("--fault", "[0, 16]", "the pinion has 17 teeth")),
    # 14b: a negative positional number is a number, refused by its range
    (["tolerances", "7", "-2", "50"], ("module_mm = -2.0 is outside its valid range",)),
    (["tolerances", "7", "2", "-50"], ("diameter_mm = -50.0 is outside its valid range",)),
    # 14c: a suffix that is not the format written
    (["simulate", "--out", "{tmp}/signals.txt"], ("--out", "an .npz", "ending in .npz")),
    (["simulate", "--out", "{tmp}/signals"], ("--out", "ending in .npz")),
    (["simulate", "--plot", "{tmp}/figure.txt"], ("--plot", "a figure", ".png")),
    (["gms", "--out", "{tmp}/g.npz"], ("--out", ".csv")),
    (["calibrate", "--measured", "{measured}", "--out", "{tmp}/f.txt"], ("--out", ".json")),
    (["analyze", "{signals}", "--plot", "{tmp}/spectrum.npz"], ("--plot", "a figure")),
]


def _inputs(tmp_path):
    """The input files of ISSUE40_CASES ({name} -> path), written afresh."""
    f = {k: tmp_path / n for k, n in (("dev", "dev.npz"), ("notzip", "notzip.npz"), ("truncated", "trunc.npz"),
                                      ("empty_npz", "empty.npz"), ("empty_csv", "empty_errs_in_um.csv"),
                                      ("blank_csv", "blank.csv"), ("bad_csv", "bad.csv"), ("measured", "m.csv"),
                                      ("table", "speed.csv"), ("fit", "fit.json"), ("signals", "s.npz"),
                                      ("spec", "spec.toml"))}
    np.savez(f["dev"], pinion_um=np.zeros((100, 40)), gear_um=np.zeros((100, 40)), coordinate="roll")
    f["notzip"].write_text("not a zip archive\n")
    f["truncated"].write_bytes(f["dev"].read_bytes()[:200])
    f["empty_npz"].write_bytes(b"")
    f["empty_csv"].write_bytes(b"")
    f["blank_csv"].write_text("\n\n")
    f["bad_csv"].write_text("speed_rps,channel\n30,vertical\n")
    f["measured"].write_text("speed_rps,load_nm,channel,rms_g\n30,10,vertical,0.5\n")
    f["table"].write_text("t_s,rps\n0,30\n1,40\n")
    f["fit"].write_text("{}\n")
    np.savez(f["signals"], t=np.arange(4.0), meta='{"fs_hz": 1000.0, "speed_rps": 30.0}', vertical=np.zeros((1, 4)))
    f["spec"].write_text("name = 'x'\n")
    (tmp_path / "dev_hard.npz").hardlink_to(f["dev"])
    (tmp_path / "dev_sym.npz").symlink_to(f["dev"])
    f["dev_hardlink"], f["dev_symlink"] = tmp_path / "dev_hard.npz", tmp_path / "dev_sym.npz"
    return f


@pytest.mark.parametrize("args, words", ISSUE40_CASES, ids=[" ".join(a) for a, _ in ISSUE40_CASES])
def test_issue40_refused_before_work_inputs_intact(args, words, tmp_path, capsys):
    if any("/proc" in a for a in args) and not os.path.isdir("/proc"):
        pytest.skip("no /proc on this system")
    files = _inputs(tmp_path)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    argv = [a.format(tmp=tmp_path, **files) for a in args]
    assert main(argv) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in cap.err, cap.err
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before, "a file was changed or written"
    assert not any(p.name.startswith(".") for p in tmp_path.rglob("*")), "a temporary was left behind"


def test_issue40_inputs_and_outputs_distinct_are_accepted(tmp_path):
    """The shared check lets distinct, writable, well-named outputs through (it must not
    refuse everything): a new file, an existing output file (overwritten later), a figure
    in another of matplotlib's formats, a folder to be created."""
    from gearjax.cli.paths import check_outputs

    files = _inputs(tmp_path)
    check_outputs([("--out", tmp_path / "new.npz", "npz"), ("--plot", tmp_path / "f.pdf", "figure")],
                  [("--deviations", files["dev"])])
    check_outputs([("--out", files["signals"], "npz")], [("--deviations", files["dev"])])
    check_outputs([("--out", tmp_path / "a" / "b", "dir")])
    assert not (tmp_path / "a").exists()
    with pytest.raises(ValueError, match="lies inside --verify"):       # an output inside an input store
        check_outputs([("--plot", tmp_path / "store.zarr" / "x.png", "figure")],
                      [("--verify", (tmp_path / "store.zarr").mkdir() or tmp_path / "store.zarr")])


def test_issue40_simulator_call_refuses_non_finite(small_sim):
    """Case 13: the pure `Simulator.__call__` (and `run`, `run_batch`) refuse a non-finite
    speed or load given as a concrete number, before tracing (a traced one: eqx.error_if,
    tests/test_runtime_checks.py)."""
    for speed, load, word in ((float("nan"), 10.0, "speed_rps = nan"), (40.0, float("inf"), "load_nm = inf"),
                              (jnp.asarray(np.nan), 10.0, "speed_rps = nan"), (np.float64(40.0), -np.inf, "load_nm")):
        for call in (small_sim, small_sim.run):
            with pytest.raises(ValueError, match=word):
                call(speed, load)
    with pytest.raises(ValueError, match="speed_rps = nan"):
        small_sim.run_batch(np.array([40.0, np.nan]), 10.0, None)
