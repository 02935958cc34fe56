"""Speed and load profiles and the rig's stiffnesses as dataset axes (issue 16 items 5-6):
each sample equals the Simulator built independently for its labels (the modal solver's
rig path: tests/test_dataset_rig_geometry.py),
the shaft follows the drawn run-up, the sample order and chunking change no bit, and bad
keys are errors naming the key."""
import dataclasses

import numpy as np
import pytest

PROFILE_SPEC = """
presets = ["bgu_spur_17_38"]
speeds_rps = {dist = "uniform", low = 10.0, high = 15.0}
loads_nm = [5.0]
grades = [5]
draws = 2
duration_s = 0.1
settle_s = 0.05
fs_hz = 16000.0
channels = ["vertical", "speed_in"]
seed = 7
method = "etdrk4"
speed_end_rps = {dist = "uniform", low = 20.0, high = 25.0}
speed_fluct_pct = {dist = "uniform", low = 0.2, high = 1.0}
speed_fluct_bw_hz = [40.0]
load_fluct_pct = {dist = "uniform", low = 10.0, high = 30.0}
load_fluct_order = [1.0]
bearing_stiffness_n_per_m = {dist = "log-uniform", low = 1e8, high = 5e8}
[advanced]
vmap_width = 2
"""


def _profiles(lab, i, key, settle, duration):
    """The speed and load profiles of sample i, built from its labels and the documented key."""
    import jax

    from gearjax.datasets.profile_axis import PROFILE_STREAM
    from gearjax.dynamics.speed import FluctuatingSpeed, PeriodicLoad, RampSpeed

    ramp = RampSpeed(lab["speed_rps"][i], lab["speed_end_rps"][i], settle, settle + duration)
    speed = FluctuatingSpeed(ramp, lab["speed_fluct_pct"][i], 40.0, key=jax.random.fold_in(key, PROFILE_STREAM))
    load = PeriodicLoad(5.0, 5.0 * lab["load_fluct_pct"][i] / 100.0, order=1.0)
    return speed, load


def test_profile_and_rig_axes_equal_the_simulator_of_each_sample():
    """Each sample equals `Simulator.run_batch` of a Simulator with its bearing stiffness,
    driven by its run-up with the drawn fluctuation and its periodic load (the key
    fold_in(draw key, PROFILE_STREAM)); the input shaft follows the drawn speed; a sample
    computed alone is bit-identical (chunking); the labels are the drawn values."""
    import gearjax.datasets as D
    from gearjax.dynamics.simulate import Simulator
    from gearjax.mesh.deviations import ProfileErrorSpec
    from gearjax.presets import get_train
    from gearjax.random import draw_keys

    spec = D.DatasetSpec.from_toml(PROFILE_SPEC)
    lab = spec.labels()
    for k, (lo, hi) in (("speed_end_rps", (20.0, 25.0)), ("speed_fluct_pct", (0.2, 1.0)), ("load_fluct_pct", (10.0, 30.0)),
                        ("bearing_stiffness_n_per_m", (1e8, 5e8))):
        assert np.all((lab[k] >= lo) & (lab[k] <= hi)) and lab[k][0] != lab[k][1], k
    y, valid = D.simulate_samples(spec, [0, 1])
    assert valid.all()
    alone, _ = D.simulate_samples(spec, [1])
    assert np.array_equal(alone[0], y[1])
    train = get_train("bgu_spur_17_38")
    for i in range(2):
        rig = train.rig.replace(bearing_stiffness_n_per_m=float(lab["bearing_stiffness_n_per_m"][i]))
        sim = Simulator(dataclasses.replace(train, rig=rig), fs_hz=16000.0, duration_s=0.1, settle_s=0.05,
                        channels=["vertical", "speed_in"])
        keys = draw_keys(7, [i])
        speed, load = _profiles(lab, i, keys[0], 0.05, 0.1)
        ref = np.asarray(sim.run_batch([speed], [load], sim.draw_excitations(keys, ProfileErrorSpec(grade=5))))[0]
        rel = np.sqrt(np.mean((y[i] - ref) ** 2, axis=-1) / np.mean(ref**2, axis=-1))
        assert np.all(rel < 1e-6), rel
        # the input shaft turns at the drawn speed: its mean over each tenth of the record
        # within 1 % of the profile's (torsional vibration averages out)
        n_in = np.asarray(speed.speed_rps(sim.times())).reshape(10, -1).mean(-1)
        got = y[i, 1].reshape(10, -1).mean(-1)
        assert np.max(np.abs(got / n_in - 1.0)) < 0.01, got / n_in
        assert n_in[-1] > 1.5 * n_in[0]                     # a run-up indeed


BAD = [
    ('method = "modal"', r"speed_end_rps: speed and load profiles need method = 'etdrk4'"),
    ('speed_fluct_pct = [13.0]', r"speed_fluct_pct = 13 is outside its valid range \[0, [0-9.]+\) %"),
    ('load_fluct_pct = [150.0]', r"load_fluct_pct\[0\] = 150\.0 is outside its valid range \[0\.0, 100\.0\] %"),
    ('load_fluct_hz = [3.0]', r"load_fluct_hz: give load_fluct_order or load_fluct_hz, not both"),
    ('load_fluct_bw_hz = [3.0]', r"load_fluct_bw_hz: a periodic load"),
    ('speed_end_rps = [160.0]', r"fs_hz = 16000 is outside its valid range"),
    ('bearing_stiffness_n_per_m = [-1.0]', r"bearing_stiffness_n_per_m\[0\] = -1\.0 is outside its valid range"),
    ('tilt_stifness_nm_per_rad = [1e8]', r"tilt_stifness_nm_per_rad: unknown key \(did you mean 'tilt_stiffness_nm_per_rad'\?\)"),
]


@pytest.mark.parametrize("line, match", BAD)
def test_bad_profile_and_rig_keys_name_the_key(line, match):
    import gearjax.datasets as D

    key = line.split(" =")[0]
    base = "\n".join(x for x in PROFILE_SPEC.splitlines() if not x.startswith(key + " ="))
    with pytest.raises(ValueError, match=match):
        D.DatasetSpec.from_toml(base.replace("[advanced]", line + "\n[advanced]"))


def test_profile_keys_need_their_partner():
    import gearjax.datasets as D

    base = "\n".join(x for x in PROFILE_SPEC.splitlines() if not x.startswith(("load_fluct", "speed_fluct")))
    for line, match in (('load_fluct_order = [1.0]', r"load_fluct_order: needs load_fluct_pct"),
                        ('speed_fluct_bw_hz = [5.0]', r"speed_fluct_bw_hz: needs speed_fluct_pct")):
        with pytest.raises(ValueError, match=match):
            D.DatasetSpec.from_toml(base.replace("[advanced]", line + "\n[advanced]"))
