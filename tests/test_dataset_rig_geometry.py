"""Random geometry as a dataset axis (issue 16 item 6): each sample gets its own assembly,
GMS and profile-error draw (a drawn teeth count: its own solver), and equals the ModalSolver of a Simulator built
on `get_train(preset, **its geometry)`; the spur path stacks the lanes' excitations as
drawn (exact jump events); bad geometry ranges are refused naming the keys."""
import numpy as np
import pytest

GEO_SPEC = """
presets = ["khk"]
speeds_rps = [20.0]
loads_nm = [10.0]
grades = [7]
draws = 2
duration_s = 0.02
settle_s = 0.01
fs_hz = 20000.0
channels = ["vertical", "mesh_force_0"]
seed = 7
teeth_gear = {dist = "choice", values = [38, 40]}
module_mm = {dist = "uniform", low = 1.8, high = 2.5}
helix_angle_deg = {dist = "uniform", low = 15.0, high = 25.0}
face_width_mm = {dist = "uniform", low = 15.0, high = 25.0}
zeta = [0.04]
bearing_stiffness_n_per_m = {dist = "log-uniform", low = 1e8, high = 5e8}
[advanced]
vmap_width = 2
"""


def test_random_geometry_samples_equal_their_own_modal_solver():
    """khk with the gear's teeth, module, helix angle, face width and the bearing stiffness
    drawn per sample (and modal damping), the two samples of one block with different teeth
    counts: each sample equals ModalSolver(Simulator(get_train("khk", **geometry) with its
    rig)) for its key (modes aligned per lane, `ModalSolver.aligned`); the nominal
    assembly is the sample's teeth count with the mid-range continuous geometry; a sample
    computed alone is bit-identical."""
    import dataclasses

    import gearjax.datasets as D
    from gearjax.dynamics.modal import ModalSolver
    from gearjax.dynamics.simulate import Simulator
    from gearjax.mesh.deviations import ProfileErrorSpec
    from gearjax.presets import get_train
    from gearjax.random import draw_keys

    spec = D.DatasetSpec.from_toml(GEO_SPEC)
    assert spec.lane_geometry_keys == ("module_mm", "helix_angle_deg", "face_width_mm")
    assert spec.random_teeth_keys == ("teeth_gear",)
    lab = spec.labels()
    assert list(lab["teeth_gear"]) == [38, 40]
    assert spec.geometry_of(1) == {"module_mm": 2.15, "teeth_gear": 40, "helix_angle_deg": 20.0, "face_width_mm": 20.0}
    assert spec.group_size == 2 and spec.random_axes == ("module_mm", "teeth_gear", "helix_angle_deg", "face_width_mm",
                                                        "bearing_stiffness_n_per_m")
    y, valid = D.simulate_samples(spec, [0, 1])
    assert valid.all()
    alone, _ = D.simulate_samples(spec, [1])
    assert np.array_equal(alone[0], y[1])
    rms = []
    for i in range(2):
        geo = {k: lab[k][i].item() for k in spec.geometry_keys}
        train = get_train("khk", **geo)
        rig = train.rig.replace(zeta=0.04, bearing_stiffness_n_per_m=float(lab["bearing_stiffness_n_per_m"][i]))
        train = dataclasses.replace(train, rig=rig)
        sim = Simulator(train, fs_hz=20000.0, duration_s=0.02, settle_s=0.01, channels=["vertical", "mesh_force_0"])
        exc = sim.draw_excitations(draw_keys(7, [i]), ProfileErrorSpec(grade=7))
        ref = np.asarray(ModalSolver(sim, max_speed_rps=100.0).run_batch([20.0], [10.0], exc))[0]
        rel = np.sqrt(np.mean((y[i] - ref) ** 2, axis=-1) / np.mean(ref**2, axis=-1))
        assert np.all(rel < 1e-6), (geo, rel)
        rms.append(np.sqrt(np.mean(ref[1] ** 2)))
    # the geometry matters: the two samples' mesh-force RMS differ by more than 1 %
    assert abs(rms[0] / rms[1] - 1.0) > 0.01, rms


def test_spur_lanes_keep_the_drawn_excitations():
    """bgu spur with random module and face width: the lanes' profile-error excitations
    have one shape, so they are stacked as drawn (the modal solver locates their jumps
    exactly, `table_points` None) and each lane's force equals its own draw's."""
    import jax

    import gearjax.datasets as D
    from gearjax.datasets import lanes, runner
    from gearjax.dynamics.simulate import Simulator
    from gearjax.mesh.deviations import ProfileErrorSpec
    from gearjax.presets import get_train
    from gearjax.random import draw_keys

    text = GEO_SPEC.replace('teeth_gear = {dist = "choice", values = [38, 40]}\n', "")
    text = text.replace('"khk"', '"bgu_spur_17_38"').replace(
        'module_mm = {dist = "uniform", low = 1.8, high = 2.5}', 'module_mm = {dist = "uniform", low = 2.5, high = 3.5}')
    text = text.replace('helix_angle_deg = {dist = "uniform", low = 15.0, high = 25.0}\n', "").replace(
        'face_width_mm = {dist = "uniform", low = 15.0, high = 25.0}', 'face_width_mm = {dist = "uniform", low = 12.0, high = 18.0}')
    spec = D.DatasetSpec.from_toml(text)
    lab = spec.labels()
    sim = runner._simulator(spec, "bgu_spur_17_38", None, spec.geometry_of(0))
    keys = draw_keys(7, [0, 1])
    forces, tau = [], np.linspace(0.0, 37.9, 997)
    for i in range(2):
        s = Simulator(get_train("bgu_spur_17_38", module_mm=float(lab["module_mm"][i]),
                                face_width_mm=float(lab["face_width_mm"][i])), fs_hz=20000.0, duration_s=0.02, settle_s=0.01)
        forces.append(s.draw_excitations(keys[i:i + 1], ProfileErrorSpec(grade=7))[0])
    solver = runner._solver(spec, "bgu_spur_17_38", geometry=spec.geometry_of(0))
    assert solver.table_points((forces[0],))[0] is None                       # jumps: used as drawn
    out = lanes._lane_forces(spec, solver, forces + [None], sim.train.stages[0])
    assert type(out).__name__ == "MeshExcitation"
    at = lambda e: np.asarray(jax.vmap(lambda x: x.force(tau))(e))           # noqa: E731  (B, n_tau)
    for i in range(2):
        got, want = at(out)[i], at(forces[i])[0]
        assert np.max(np.abs(got - want)) <= 1e-9 * np.max(np.abs(want))
    assert np.max(np.abs(at(forces[0])[0] - at(forces[1])[0])) > 0.1 * np.max(np.abs(at(forces[0])))  # distinct draws
    assert np.all(at(out)[2] == 0.0)                                           # an ideal lane: no force
    assert sim.train.stages[0].geometry.module_mm == 3.0                       # the group's mid-range assembly


@pytest.mark.parametrize("line, match", [
    # spur to helical on point-sampled tables (the group's preset; the default cell means have no jumps)
    ('presets = ["bgu_spur_17_38"]\nhelix_angle_deg = {dist = "uniform", low = 0.0, high = 25.0}',
     r"module_mm, helix_angle_deg, face_width_mm: the GMS at preset bgu_spur_17_38 with .* has \d+ jump cells, "
     r"the mid-range geometry's 0"),
    ('teeth_gear = {dist = "integer", low = 38, high = 200}', r"teeth_gear: a random teeth count takes at most 64 values"),
    ('ecc_gear_um = [10.0]', r"module_mm: random geometry with ecc_gear_um is not supported"),
    ('faults = ["missing:wheel=gear,tooth=0"]', r"module_mm: random geometry with faults is not supported"),
    ('module_mm = {dist = "uniform", low = 1.8, high = 200.0}', r"module_mm\.high = 200\.0 is outside its valid range"),
])
def test_bad_random_geometry_names_the_key(line, match):
    import gearjax.datasets as D

    keys = [x.split(" =")[0] for x in line.splitlines()]
    base = "\n".join(x for x in GEO_SPEC.splitlines() if not any(x.startswith(k + " =") for k in keys))
    with pytest.raises(ValueError, match=match):
        D.DatasetSpec.from_toml(base.replace("[advanced]", line + "\n[advanced]"))
