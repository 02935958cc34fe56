"""Random axes of dataset specs (issue 16 items 5-6, issue 15 item 3): distributions,
reproducibility from (seed, sample index), unknown keys, a KS test of every distribution at
1 %; the faults axis (labels, store round trip, faulty vs healthy), the grade, damping,
modulation and measurement-chain axes, and bad specs (ValueError naming the key, CLI exit 2).

One small store spec (khk, 16 kHz, 0.02 s, 4 samples) carries every optional axis; it is
generated three times (two chunkings), so the compiles are paid once."""
import numpy as np
import pytest
from scipy import stats

from gearjax.datasets.axes import RandomAxis, axis_stream, parse_axis

N = 4000


def test_reproducible_and_independent_of_the_index_set():
    ax = parse_axis("speeds_rps", {"dist": "uniform", "low": 10.0, "high": 40.0}, 0.0, 1000.0, lo_open=True)
    a = ax.sample(3, np.arange(100))
    np.testing.assert_array_equal(a[37:60], ax.sample(3, np.arange(37, 60)))      # chunking changes nothing
    np.testing.assert_array_equal(a[[5, 2, 99]], ax.sample(3, [5, 2, 99]))
    assert not np.array_equal(a, ax.sample(4, np.arange(100)))                  # the seed matters
    other = parse_axis("loads_nm", {"dist": "uniform", "low": 10.0, "high": 40.0}, 0.0, 1e6)
    assert abs(np.corrcoef(a, other.sample(3, np.arange(100)))[0, 1]) < 0.3       # axes draw independently
    assert axis_stream("speeds_rps") >= 2**31 and axis_stream("speeds_rps") != axis_stream("loads_nm")


@pytest.mark.parametrize("table, cdf", [
    ({"dist": "uniform", "low": 10.0, "high": 40.0}, stats.uniform(10.0, 30.0).cdf),
    ({"dist": "log-uniform", "low": 5.0, "high": 50.0}, stats.loguniform(5.0, 50.0).cdf),
    ({"dist": "normal", "mean": 10.0, "sd": 2.0, "low": 7.0, "high": 20.0},
     stats.truncnorm((7.0 - 10.0) / 2.0, (20.0 - 10.0) / 2.0, loc=10.0, scale=2.0).cdf),
])
def test_continuous_distributions_pass_ks_at_1pct(table, cdf):
    x = parse_axis("loads_nm", table, 0.0, 1e6).sample(0, np.arange(N))
    assert x.min() >= table["low"] and x.max() <= table["high"]
    assert stats.kstest(x, cdf).pvalue > 0.01


def test_choice_frequencies():
    """Choice with weights 1:2:1: chi-square of the counts at 1 %."""
    ax = parse_axis("loads_nm", {"dist": "choice", "values": [5.0, 10.0, 20.0], "weights": [1, 2, 1]}, 0.0, 1e6)
    x = ax.sample(1, np.arange(N))
    counts = [int(np.sum(x == v)) for v in (5.0, 10.0, 20.0)]
    assert sum(counts) == N
    assert stats.chisquare(counts, [N / 4, N / 2, N / 4]).pvalue > 0.01
    assert ax.to_dict() == {"dist": "choice", "values": [5.0, 10.0, 20.0], "weights": [0.25, 0.5, 0.25]}
    assert ax.bounds == (5.0, 20.0)


@pytest.mark.parametrize("table, match", [
    ({"dist": "uniform", "low": 1.0, "hgh": 2.0}, r"speeds_rps\.hgh: unknown key for dist = 'uniform'"),
    ({"low": 1.0, "high": 2.0}, r"speeds_rps\.dist: required key is missing"),
    ({"dist": "gamma", "low": 1.0}, r"speeds_rps\.dist = 'gamma' is not one of"),
    ({"dist": "uniform", "low": 1.0}, r"speeds_rps\.high: required key is missing"),
    ({"dist": "uniform", "low": -1.0, "high": 2.0}, r"speeds_rps\.low = -1\.0 is outside its valid range \(0\.0, 1000\.0\] rps"),
    ({"dist": "uniform", "low": 5.0, "high": 2.0}, r"speeds_rps\.high = 2\.0 is outside its valid range"),
    ({"dist": "normal", "mean": 50.0, "sd": 1.0, "low": 1.0, "high": 20.0}, r"speeds_rps\.mean = 50\.0 is outside"),
    ({"dist": "normal", "mean": 5.0, "sd": 0.0, "low": 1.0, "high": 20.0}, r"speeds_rps\.sd = 0\.0 is outside"),
    ({"dist": "choice", "values": [1.0, 2.0], "weights": [1.0]}, r"speeds_rps\.weights has 1 values"),
    ([1.0, "x"], r"must be a list of values or a distribution table"),
])
def test_bad_tables_name_the_key(table, match):
    with pytest.raises(ValueError, match=match):
        parse_axis("speeds_rps", table if isinstance(table, dict) else "x", 0.0, 1000.0, lo_open=True, unit="rps")


# ---------------------------------------------------------------------- in a spec
SPEC = """
presets = ["bgu_spur_17_38"]
speeds_rps = {dist = "uniform", low = 10.0, high = 15.0}
loads_nm = {dist = "choice", values = [2.0, 5.0]}
grades = [0, 5]
draws = 4
duration_s = 0.02
settle_s = 0.01
fs_hz = 16000.0
channels = ["vertical"]
seed = 7
[advanced]
vmap_width = 2
"""


def test_spec_with_random_axes_labels_and_round_trip():
    import gearjax.datasets as D

    spec = D.DatasetSpec.from_toml(SPEC)
    assert spec.random_axes == ("speeds_rps", "loads_nm") and spec.n_samples == 8 and spec.grid_shape == (1, 2, 1, 1, 4)
    lab = spec.labels()
    assert np.all((lab["speed_rps"] >= 10.0) & (lab["speed_rps"] <= 15.0)) and len(set(lab["speed_rps"])) == 8
    assert set(lab["load_nm"]) <= {2.0, 5.0}
    np.testing.assert_array_equal(spec.labels([4, 1])["speed_rps"], lab["speed_rps"][[4, 1]])
    again = D.DatasetSpec.from_toml(spec.to_toml())
    assert again == spec and again.to_json() == spec.to_json()
    np.testing.assert_array_equal(again.labels()["speed_rps"], lab["speed_rps"])
    big = D.DatasetSpec.from_toml(SPEC.replace("draws = 4", "draws = 2000"))
    assert stats.kstest(big.labels()["speed_rps"], stats.uniform(10.0, 5.0).cdf).pvalue > 0.01


@pytest.mark.parametrize("line, match", [
    ('speeds_rps = {dist = "uniform", low = 10.0, hihg = 15.0}', r"speeds_rps\.hihg: unknown key"),
    ('speeds_rps = {dist = "uniform", low = 10.0, high = 2000.0}', r"speeds_rps\.high = 2000\.0 is outside its valid range"),
    ('speeds_rps = {dist = "uniform", low = 10.0, high = 300.0}', r"fs_hz"),
])
def test_spec_bad_axes(line, match):
    import gearjax.datasets as D

    text = SPEC.replace('speeds_rps = {dist = "uniform", low = 10.0, high = 15.0}', line)
    with pytest.raises(ValueError, match=match):
        D.DatasetSpec.from_toml(text)


# ---------------------------------------------------------------------- optional axes
AXES_SPEC = """
presets = ["khk"]
speeds_rps = {dist = "uniform", low = 10.0, high = 15.0}
loads_nm = {dist = "choice", values = [2.0, 5.0]}
grades = {dist = "choice", values = [0, 6]}
faults = ["healthy", {type = "spall", wheel = "pinion", tooth = 0, start = 0.2, end = 0.8, band_mm = [0.0, 4.0], \
depth_um = {dist = "uniform", low = 20.0, high = 80.0}}]
zeta = {dist = "uniform", low = 0.03, high = 0.07}
ecc_gear_um = {dist = "uniform", low = 5.0, high = 30.0}
ecc_phase_gear_deg = {dist = "uniform", low = -180.0, high = 180.0}
snr_db = {dist = "uniform", low = 10.0, high = 30.0}
path_resonance_hz = {dist = "log-uniform", low = 3000.0, high = 6000.0}
path_zeta = [0.1]
draws = 2
duration_s = 0.02
settle_s = 0.01
fs_hz = 16000.0
channels = ["vertical"]
seed = 3
[advanced]
vmap_width = 2
"""
LABELS = ("sample", "preset", "grade", "speed_rps", "load_nm", "draw", "seed", "fault", "fault_type", "fault_wheel",
          "fault_tooth", "fault_start", "fault_end", "fault_depth_um", "fault_band_z0_mm", "fault_band_z1_mm", "zeta",
          "ecc_gear_um", "ecc_phase_gear_deg", "snr_db", "path_resonance_hz", "path_zeta")


def test_optional_axes_grid_labels_round_trip():
    import gearjax.datasets as D

    spec = D.DatasetSpec.from_toml(AXES_SPEC)
    assert spec.grid_names == ("presets", "grades", "faults", "speeds_rps", "loads_nm", "zeta", "ecc_gear_um",
                               "ecc_phase_gear_deg", "snr_db", "path_resonance_hz", "path_zeta")
    assert spec.n_samples == 4 and spec.group_size == 2
    lab = spec.labels()
    assert list(lab["fault_type"]) == ["healthy", "healthy", "spall", "spall"]
    assert list(lab["fault_wheel"]) == ["", "", "pinion", "pinion"] and np.isnan(lab["fault_tooth"][:2]).all()
    assert np.isnan(lab["fault_depth_um"][:2]).all() and np.all((lab["fault_depth_um"][2:] >= 20.0) & (lab["fault_depth_um"][2:] <= 80.0))
    np.testing.assert_array_equal(lab["fault_band_z1_mm"][2:], [4.0, 4.0])
    # a random size is drawn from (seed, sample, "faults[1].depth_um") only
    from gearjax.datasets.axes import parse_axis as pa
    ax = pa("faults[1].depth_um", {"dist": "uniform", "low": 20.0, "high": 80.0}, 0.0, None)
    np.testing.assert_array_equal(lab["fault_depth_um"][2:], ax.sample(3, [2, 3]))
    assert set(lab["grade"]) <= {0, 6} and lab["grade"].dtype == np.int64
    assert np.all(lab["path_zeta"] == 0.1)
    again = D.DatasetSpec.from_toml(spec.to_toml())
    assert again == spec and again.to_json() == spec.to_json()
    for k, v in lab.items():
        np.testing.assert_array_equal(D.DatasetSpec.from_dict(__import__("json").loads(spec.to_json())).labels()[k], v)
    # a spec without the optional keys keeps its dict, grid and labels (stores resume and stay bit-identical)
    old = D.DatasetSpec.from_toml(SPEC)
    assert "faults" not in old.to_dict() and "zeta" not in old.to_dict() and old.grid_shape == (1, 2, 1, 1, 4)
    assert set(old.labels()) == {"sample", "preset", "grade", "speed_rps", "load_nm", "draw"}


def test_label_distributions_of_the_optional_axes_pass_ks_at_1pct():
    """2000 samples, labels only (no simulation): KS for the continuous axes and the fault
    size, chi-square for the integer grade, at 1 %; the fault axis splits the samples."""
    import gearjax.datasets as D

    text = (AXES_SPEC.replace("draws = 2", "draws = 1000").replace("seed = 3", "seed = 0")
            .replace('grades = {dist = "choice", values = [0, 6]}', 'grades = {dist = "integer", low = 3, high = 7}')
            .replace('snr_db = {dist = "uniform", low = 10.0, high = 30.0}',
                     'snr_db = {dist = "normal", mean = 20.0, sd = 5.0, low = 5.0, high = 40.0}'))
    spec = D.DatasetSpec.from_toml(text)
    lab = spec.labels()
    assert spec.n_samples == 2000
    faulty = lab["fault"] == 1
    assert faulty.sum() == 1000 and np.all(lab["fault_type"][faulty] == "spall")
    checks = [(lab["fault_depth_um"][faulty], stats.uniform(20.0, 60.0).cdf),
              (lab["speed_rps"], stats.uniform(10.0, 5.0).cdf), (lab["zeta"], stats.uniform(0.03, 0.04).cdf),
              (lab["ecc_gear_um"], stats.uniform(5.0, 25.0).cdf),
              (lab["ecc_phase_gear_deg"], stats.uniform(-180.0, 360.0).cdf),
              (lab["path_resonance_hz"], stats.loguniform(3000.0, 6000.0).cdf),
              (lab["snr_db"], stats.truncnorm(-3.0, 4.0, loc=20.0, scale=5.0).cdf)]
    for x, cdf in checks:
        assert stats.kstest(x, cdf).pvalue > 0.01
    counts = [int(np.sum(lab["grade"] == g)) for g in range(3, 8)]
    assert sum(counts) == 2000 and stats.chisquare(counts).pvalue > 0.01
    # the axes draw independently of each other (distinct streams)
    assert abs(np.corrcoef(lab["zeta"], lab["ecc_gear_um"])[0, 1]) < 0.1


BAD = [
    ('faults = ["healthy", "spal:tooth=0"]', r"faults\[1\]: fault type 'spal' is unknown"),
    ('faults = ["missing:wheel=gear,tooth=99"]', r"faults\[0\]\.tooth = 99 is outside its valid range \[0, 39\] .*\(preset khk\)"),
    ('faults = [{type = "spall", wheel = "gear", band_mm = [0.0, 2.0], depht_um = 30.0}]',
     r"faults\[0\]\.depht_um: unknown key for type = 'spall' \(did you mean 'depth_um'\?\)"),
    ('faults = [{wheel = "gear"}]', r"faults\[0\]\.type: required key is missing"),
    ('faults = [{type = "missing", tooth = {dist = "choice", values = [0, 1]}}]', r"faults\[0\]\.tooth cannot be a distribution"),
    ('faults = [{type = "spall", depth_um = 30.0}]', r"faults\[0\]\.band_mm: required key is missing"),
    ('faults = [{type = "spall", band_mm = [0.0, 2.0], depth_um = {dist = "uniform", low = 20.0, high = 5000.0}}]',
     r"faults\[0\]\.depth_um = 5000\.0 is outside its valid range .* \(preset khk\)"),
    ('faults = [{type = "crack", depth_mm = {dist = "uniform", low = 1.0, hgh = 2.0}}]', r"faults\[0\]\.depth_mm\.hgh: unknown key"),
    ('faults = ["healthy", "healthy"]', r"faults has duplicate values"),
    ('faults = "missing"', r"faults must be a non-empty list"),
    ('zetta = [0.05]', r"zetta: unknown key \(did you mean 'zeta'\?\)"),
    ('zeta = [1.5]', r"zeta\[0\] = 1\.5 is outside its valid range"),
    ('ecc_phase_pinion_deg = [10.0]', r"ecc_phase_pinion_deg: needs ecc_pinion_um"),
    ('path_zeta = [0.1]', r"path_zeta: needs path_resonance_hz"),
    ('path_resonance_hz = [100.0]', r"path_resonance_hz: the path's decay time"),
    ('pitch_grade = [5]\nf_pt_um = [3.0]', r"f_pt_um: give pitch_grade or f_pt_um, not both"),
    ('pitch_grade = {dist = "uniform", low = 1.0, high = 5.0}', r"pitch_grade\.dist = 'uniform' is not one of"),
    ('snr_db = {dist = "uniform", low = 10.0, high = 300.0}', r"snr_db\.high = 300\.0 is outside its valid range"),
]


@pytest.mark.parametrize("line, match", BAD)
def test_bad_optional_axes_name_the_key(line, match):
    import gearjax.datasets as D

    base = "\n".join(x for x in AXES_SPEC.splitlines()
                     if not x.startswith(("faults", "zeta", "ecc", "snr", "path")))
    with pytest.raises(ValueError, match=match):
        D.DatasetSpec.from_toml(base.replace("[advanced]", line + "\n[advanced]"))


def test_bad_grades_axis_names_the_key():
    import gearjax.datasets as D

    for line, match in (('grades = {dist = "integer", low = 3, high = 13}', r"grades \(grade 13\)"),
                        ('grades = {dist = "choice", values = [2, 40]}', r"grades\.values\[1\]"),
                        ('grades = {dist = "normal", mean = 5.0, sd = 1.0, low = 2.0, high = 8.0}', r"grades\.dist")):
        with pytest.raises(ValueError, match=match):
            D.DatasetSpec.from_toml(AXES_SPEC.replace('grades = {dist = "choice", values = [0, 6]}', line))


def test_cli_bad_fault_spec_one_line_exit_2(tmp_path, capsys):
    from gearjax.cli.app import main

    bad = tmp_path / "bad.toml"
    bad.write_text(AXES_SPEC.replace("depth_um = {dist", "depht_um = {dist"))
    out = tmp_path / "x.zarr"
    assert main(["dataset", "--spec", str(bad), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "faults[1].depht_um: unknown key" in err[0] and "did you mean 'depth_um'" in err[0]
    assert not out.exists()


GEO_SPEC = AXES_SPEC.split("faults")[0].replace('grades = {dist = "choice", values = [0, 6]}', "grades = [6]") + \
    'face_width_mm = [15.0, 20.0]\nteeth_gear = [40]\ndraws = 2\nduration_s = 0.02\nsettle_s = 0.01\nfs_hz = 16000.0\n' \
    'channels = ["vertical"]\nseed = 1\n[advanced]\nvmap_width = 2\n'


def test_geometry_grid_groups_and_equals_its_own_simulator():
    """A geometry grid (issue 15 item 3, grid values only): one group per geometry, labels,
    and a group's samples equal, bit for bit, the modal solver of a Simulator built on
    `get_train(preset, **geometry)` for the same draws."""
    import gearjax.datasets as D
    from gearjax.dynamics.modal import ModalSolver
    from gearjax.dynamics.simulate import Simulator
    from gearjax.mesh.deviations import ProfileErrorSpec
    from gearjax.presets import get_train
    from gearjax.random import draw_keys

    spec = D.DatasetSpec.from_toml(GEO_SPEC)
    assert spec.grid_names[:4] == ("presets", "teeth_gear", "face_width_mm", "grades") and spec.group_size == 2
    lab = spec.labels()
    np.testing.assert_array_equal(lab["face_width_mm"], [15.0, 15.0, 20.0, 20.0])
    assert lab["teeth_gear"].dtype == np.int64 and spec.geometry_of(3) == {"teeth_gear": 40, "face_width_mm": 20.0}
    y, valid = D.simulate_samples(spec, [0, 1])
    sim = Simulator(get_train("khk", face_width_mm=15.0, teeth_gear=40), fs_hz=16000.0, duration_s=0.02,
                    settle_s=0.01, channels=["vertical"])
    exc = sim.draw_excitations(draw_keys(1, [0, 1]), ProfileErrorSpec(grade=6))
    ref = np.asarray(ModalSolver(sim, max_speed_rps=100.0).run_batch(lab["speed_rps"][:2], lab["load_nm"][:2], exc))
    assert valid.all() and np.array_equal(y, ref)
    for line, match in (('teeth_pinion = {dist = "integer", low = 18, high = 200}', r"teeth_pinion: a random teeth "
                         r"count takes at most 64 values"),
                        ("helix_angle_deg = [50.0]", r"helix_angle_deg\[0\] = 50\.0 is outside its valid range"),
                        ("teeth_pinion = [2]", r"teeth_pinion\[0\] = 2 is outside its valid range"),
                        ("module_mm = [0.0]", r"module_mm\[0\] = 0\.0 is outside its valid range")):
        with pytest.raises(ValueError, match=match):
            D.DatasetSpec.from_toml(GEO_SPEC.replace("face_width_mm = [15.0, 20.0]", line))


def test_optional_axes_store_reproducible_chunk_invariant_and_labelled(tmp_path):
    """Two runs with the same seed give identical stores (signals, flags, every label);
    another chunking does not change a bit; xarray.open_zarr gives the labels; the faulty
    samples differ from the healthy version of the same draw, and their GMS is
    `faulty_gms` of the drawn depth."""
    import xarray as xr

    import gearjax.datasets as D
    from gearjax.datasets import lanes, runner
    from gearjax.datasets.fault_axis import gms_tables
    from gearjax.mesh.faults import faulty_gms
    from gearjax.presets import get_train
    from gearjax.random import draw_keys

    spec = D.DatasetSpec.from_toml(AXES_SPEC)
    paths = [tmp_path / f"{n}.zarr" for n in "abc"]
    for p, c in zip(paths, (4, 4, 2)):
        D.generate(spec, p, chunk_size=c)
    ds = [xr.open_zarr(p) for p in paths]
    lab = spec.labels()
    for d in ds[1:]:
        assert np.array_equal(ds[0]["signals"].values.view(np.uint32), d["signals"].values.view(np.uint32))
        assert np.array_equal(ds[0]["valid"].values, d["valid"].values)
        for k in LABELS:
            np.testing.assert_array_equal(d[k].values, ds[0][k].values)
    for k in LABELS[:-1]:
        if k != "seed":
            v = ds[0][k].values
            np.testing.assert_array_equal(v.astype(object) if v.dtype.kind in "OUT" else v, lab[k])
    assert list(ds[0]["fault_type"].values) == ["healthy", "healthy", "spall", "spall"]
    assert ds[0]["fault_depth_um"].attrs["units"] == "um" and ds[0]["snr_db"].attrs["units"] == "dB"
    y = ds[0]["signals"].values.astype(np.float64)
    assert np.all(ds[0]["valid"].values) and np.all(np.isfinite(y))
    # the store's faulty samples against the healthy version of the same draws (same lanes)
    h = lanes.run_block(spec, runner._simulator(spec, "khk"), runner._solver(spec, "khk"), spec.faults[0],
                        spec.labels([2, 3]), draw_keys(spec.seed, [2, 3]))
    h = lanes.apply_chain(spec, h, spec.labels([2, 3])).astype(np.float32).astype(np.float64)
    rel = np.sqrt(np.mean((y[2:] - h) ** 2, axis=(1, 2)) / np.mean(h**2, axis=(1, 2)))
    assert np.all(rel > 1e-4), rel                      # (the healthy samples 0, 1 have other draws)
    # the batched, traced GMS tables against `faulty_gms` (the Simulator's assembly) at the
    # mid-range depth (compiled already by the group's Simulator), and the drawn depth matters
    st = get_train("khk").stages[0]
    g, _, P = gms_tables(st, spec.faults[1], {"depth_um": np.array([50.0, lab["fault_depth_um"][3]])}, 2)
    ref = faulty_gms(st.geometry, [spec.faults[1].fault()], st.gms, 512)
    assert spec.faults[1].fault().depth_um == 50.0
    assert P == 20 and np.max(np.abs(g[0] - ref.gms)) <= 1e-9 * np.max(ref.gms)
    assert np.max(np.abs(g[0] - g[1])) > 1e-6 * np.max(ref.gms)


def test_fault_labels_equal_fault_label_of_each_drawn_fault():
    """The vectorised fault labels equal `fault_label` of each sample's fault, built with
    its drawn sizes (a crack of constant depth: depth_end_mm = the drawn depth_mm)."""
    from gearjax.datasets.fault_axis import fault_labels, parse_faults, random_values
    from gearjax.mesh.faults import fault_label

    es = parse_faults(["healthy", "missing:wheel=gear,tooth=0",
                       {"type": "crack", "wheel": "pinion", "tooth": 2, "depth_mm": {"dist": "uniform", "low": 0.5, "high": 1.0}},
                       {"type": "spall", "wheel": "gear", "tooth": 0, "start": 0.2, "end": 0.8, "band_mm": [0.0, 2.0],
                        "depth_um": {"dist": "uniform", "low": 20.0, "high": 80.0}}], ["khk"])
    which, g = np.array([0, 1, 2, 2, 3, 3]), np.arange(6)
    lab = fault_labels(es, which, 5, g)
    for r in range(2, 6):
        e = es[which[r]]
        ref = fault_label(e.fault({k: v[0] for k, v in random_values(e, 5, g[[r]]).items()}))
        for k, v in ref.items():
            assert lab[{"type": "fault_type", "wheel": "fault_wheel", "tooth": "fault_tooth"}.get(k, f"fault_{k}")][r] == v
    assert np.isnan(lab["fault_depth_um"][:4]).all() and lab["fault_type"][1] == "missing"
    assert len(set(lab["fault_depth_mm"][2:4])) == 2


@pytest.mark.parametrize("pitch", ['f_pt_um = {dist = "uniform", low = 1.0, high = 8.0}', "pitch_grade = [4, 7]"])
def test_lane_modulation_equals_modulated_excitations(pitch):
    """Per-lane eccentricity and pitch forces (a block's lanes) equal those of
    `modulated_excitations` for each sample's own values and pitch key (f_pt_um: a 1 um
    draw scaled, exact to rounding; pitch_grade: per-grade draws selected by lane)."""
    import gearjax.datasets as D
    from gearjax.datasets import lanes, runner
    from gearjax.dynamics.modulated import modulated_excitations
    from gearjax.mesh.modulation import Eccentricity, PitchErrorSpec
    from gearjax.random import draw_keys

    text = AXES_SPEC.replace("ecc_gear_um", 'ecc_pinion_um = [12.0]\necc_gear_um').replace("[advanced]", pitch + "\n[advanced]")
    spec = D.DatasetSpec.from_toml(text)
    g = np.array([1, 2])                       # two pitch-grid positions: grades 4 and 7
    L = spec.labels(g)
    sim = runner._simulator(spec, "khk")
    parts = lanes._modulation(spec, sim, L, draw_keys(spec.seed, g), "mesh")
    tau = np.linspace(0.0, 40.0, 4001)
    mine = sum(np.asarray(jax_vmap_force(p, tau)) for p in parts)
    for i, gi in enumerate(g):
        ecc = Eccentricity(12.0, float(L["ecc_gear_um"][i]), 0.0, float(L["ecc_phase_gear_deg"][i]))
        ps = PitchErrorSpec(f_pt_um=float(L["f_pt_um"][i])) if "f_pt" in pitch else PitchErrorSpec(grade=int(L["pitch_grade"][i]))
        ref = modulated_excitations(sim, 3, eccentricity=ecc, pitch=ps, seed=spec.seed)[0]
        want = np.asarray(jax_vmap_force(ref, tau))[gi]
        np.testing.assert_allclose(mine[i], want, rtol=0, atol=1e-9 * np.max(np.abs(want)))
    if "grade" in pitch:
        assert list(L["pitch_grade"]) == [4, 7]


def jax_vmap_force(batched, tau):
    import jax

    return jax.vmap(lambda e: e.force(tau))(batched)
