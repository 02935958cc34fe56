"""Tooth faults (gearjax.mesh.faults): validation, spec syntax, the faulty GMS over the
fault period against the group's spur model (tests/data/bgu-spur, README section
"Replayable profile errors, single terms, and faults"), the helical band's window in
paper mode, the multi-period GMS table in the simulator, severity gradients, the CLI.

Measured numbers these tolerances come from: docs/faults.md (`python -m gearjax.reference faults`)."""
import functools
import math
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gearjax.mesh import faults as F
from gearjax.mesh.gms import gms_cycle
from gearjax.mesh.stiffness import GMSOptions, PaperGMS
from gearjax.presets import get_preset, get_train, gms_options_for
from gearjax.reference import bgu as CB
from gearjax.reference import faults as CF

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "tests" / "data" / "bgu-spur"
PRESET = "bgu_spur_17_38"


# ------------------------------------------------------------------ validation and specs
@pytest.mark.parametrize("make, field", [
    (lambda: F.FaceFault(start=0.8, end=0.2, depth_coef=0.5), "end"),
    (lambda: F.FaceFault(start=-0.1, end=0.5, depth_coef=0.5), "start"),
    (lambda: F.FaceFault(depth_coef=1.5), "depth_coef"),
    (lambda: F.FaceFault(depth_coef=0.5, depth_um=10), "depth_coef or depth_um"),
    (lambda: F.FaceFault(depth_um=-3), "depth_um"),
    (lambda: F.FaceFault(depth_coef=0.5, band_mm=(4, 2)), "band_mm[1]"),
    (lambda: F.FaceFault(depth_coef=0.5, contact="maybe"), "contact"),
    (lambda: F.FaceFault(depth_coef=0.5, band_mm=(0, 2), contact="bgu"), "band_mm = None"),
    (lambda: F.ToothBreakage(model="plate"), "model"),
    (lambda: F.ToothBreakage(height_mm=0), "height_mm"),
    (lambda: F.ToothBreakage(extent_mm=-1), "extent_mm"),
    (lambda: F.MissingTooth(wheel="rack"), "wheel"),
    (lambda: F.MissingTooth(tooth=-1), "tooth"),
    (lambda: F.RootCrack(angle_deg=95), "angle_deg"),
    (lambda: F.RootCrack(depth_mm=-1), "depth_mm"),
])
def test_constructor_refuses_bad_fields(make, field):
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        make()


@pytest.mark.parametrize("fault, field", [
    (F.FaceFault(depth_coef=0.5, band_mm=(10, 16)), "band_mm"),          # outside the 15 mm face
    (F.ToothBreakage(height_mm=8), "height_mm"),                         # deeper than the 6.75 mm tooth
    (F.ToothBreakage(extent_mm=20), "extent_mm"),
    (F.MissingTooth(tooth=38), "tooth"),                                 # the gear has 38 teeth
    (F.MissingTooth(wheel="pinion", tooth=17), "tooth"),
    (F.RootCrack(depth_mm=5.0, angle_deg=60), "depth_mm"),               # through the centre line
    (F.FaceFault(depth_um=5000, band_mm=(0, 2)), "depth_um"),            # deeper than the chord allows
    (F.FaceFault(depth_coef=0.5, contact="bgu"), "helix_angle_deg"),      # the spur convention on khk
])
def test_geometry_checks_name_the_field(fault, field):
    cfg = get_preset("khk" if field == "helix_angle_deg" else PRESET)
    with pytest.raises(ValueError, match=field):
        F.check_faults(cfg, [fault])


def test_spec_round_trip_and_errors():
    for spec in ("spall:wheel=gear,tooth=3,start=0.2,end=0.8,depth_um=50,band_mm=0:2",
                 "missing:tooth=5", "breakage:height_mm=5,extent_mm=12,tip_loss_mm=3",
                 "breakage:height_mm=5,extent_mm=12,tip_loss_mm=3,model=beam",
                 "through:start=0.2,end=0.8,depth_coef=0.5,contact=bgu",
                 "through:start=0.2,end=0.8,depth_coef=0.5", "destruction:wheel=pinion,start=0.2,end=0.9",
                 "crack:depth_mm=1.5,angle_deg=45,depth_end_mm=0.5"):
        f = F.parse_fault(spec)
        assert F.parse_fault(F.fault_spec(f)) == f
    assert F.parse_fault("spall:band_mm=1:3,depth_um=40").band_mm == (1.0, 3.0)
    for bad, word in (("", "empty"), ("pit:tooth=1", "unknown"), ("missing:color=red", "unknown key"),
                      ("spall:depth_um=40", "band_mm"), ("spall:band_mm=1,depth_um=4", "z0:z1"),
                      ("missing:tooth=x", "not a number"), ("through:start=0.1,end=0.5", "depth"),
                      ("missing:tooth", "key=value")):
        with pytest.raises(ValueError, match=word):
            F.parse_fault(bad)


def test_two_recesses_on_one_tooth_refused():
    cfg = get_preset(PRESET)
    with pytest.raises(ValueError, match="at most one recess"):
        F.check_faults(cfg, [F.FaceFault(depth_coef=0.5), F.ToothDestruction()])


def test_labels():
    lab = F.fault_label(F.FaceFault(tooth=2, depth_um=40, band_mm=(0, 2)))
    assert lab["type"] == "spall" and lab["tooth"] == 2 and lab["depth_um"] == 40 and lab["band_z1_mm"] == 2
    assert F.fault_label(F.FaceFault(depth_coef=0.5))["type"] == "through_face"


# ------------------------------------------------------------------ GMS against the group's model
def test_healthy_part_of_the_faulty_table_is_gms_cycle():
    """A faulty table's healthy reference is the one-period GMS, tiled."""
    cfg, opts = get_preset(PRESET), gms_options_for(PRESET)
    fg = F.faulty_gms(cfg, [F.MissingTooth()], opts, n_per_mesh=64)
    _, k1 = gms_cycle(cfg, opts, 64)
    assert fg.n_periods == 38 and fg.gms.shape == (38 * 64,)
    np.testing.assert_allclose(np.asarray(fg.healthy), np.tile(np.asarray(k1), 38), rtol=1e-6)
    # pairs away from the missing tooth are untouched; its pair's share is gone
    g, h = np.asarray(fg.gms), np.asarray(fg.healthy)
    np.testing.assert_allclose(g[2 * 64:], h[2 * 64:], rtol=1e-6)
    assert np.all(g[:64] < 0.75 * h[:64])


# (case, GMS worst tolerance): the achieved max |k - k_ref| / k_ref_healthy (measured on
# this code, gearjax.reference.faults; docs/faults.md) x 1.7-2, rounded up: missing
# 0.059 % -> 0.1 %, partial face 2.17 % -> 4 % (the reference's wider section changes,
# docs/faults.md), breakage 0.152 % -> 0.3 % (the reference's wide beam, model="beam"),
# through face 0.059 % -> 0.1 % (its convention, contact="bgu"), destruction 0.104 % ->
# 0.2 %. Before: 1 %, 5 %, 0.5 %, 0.5 %, 1 % (8-17x the missing / through / destruction error).
GMS_CASES = [("s17_38_fault_missing_tooth", 0.001), ("s17_38_fault_partial_face", 0.04),
             ("s17_38_fault_tooth_breakage", 0.003), ("s17_38_fault_through_face", 0.001),
             ("s17_38_fault_tooth_destruction", 0.002)]
# The faulted interval's start and length [mesh cycles] on the reference's grid (1178 points
# per mesh, 8.5e-4 mesh cycles apart): achieved 0 / 0 for every case but destruction's length,
# -0.0017 (2 points; docs/faults.md). Tolerance: under 2 points (one point of slack where 0
# is achieved: a threshold crossing may round to the neighbouring point), under 4 for
# destruction's length (2 achieved). Before: 0.01 mesh cycles (12 points) for all.
GRID = 1.0 / 1178
INTERVAL_TOL = {"s17_38_fault_tooth_destruction": (2 * GRID, 4 * GRID)}


@pytest.mark.parametrize("case, tol", GMS_CASES)
def test_faulty_gms_against_reference(case, tol):
    r = CF.gms_comparison(case, REF)
    assert r["gms_compared_fraction"] > 0.9
    assert r["gms_worst_rel_err"] < tol, r
    t_start, t_len = INTERVAL_TOL.get(case, (2 * GRID, 2 * GRID))
    assert abs(r["interval_start_err"]) < t_start and abs(r["interval_length_err"]) < t_len, r


def test_through_face_reference_lies_between_lost_and_kept_contact():
    """The reference's through-face GMS is neither physical limit (docs/faults.md): it lies
    between gearjax's "lost" (recessed flank unloaded) and "kept" (in contact, thinned
    section) versions over the faulted interval."""
    cfg, opts = get_preset(PRESET), gms_options_for(PRESET)
    g = np.loadtxt(REF / "s17_38_fault_through_face_gms_cycle.csv", delimiter=",")
    sel = g[:, 0] * 17 < 1.6
    tau, G = g[sel, 0] * 17, g[sel, 1]
    kept = np.asarray(F.faulty_gms_at(cfg, [F.FaceFault(start=0.2, end=0.8, depth_coef=0.5, contact="kept")], tau,
                                      opts)[0])
    lost = np.asarray(F.faulty_gms_at(cfg, [F.FaceFault(start=0.2, end=0.8, depth_coef=0.5)], tau, opts)[0])
    healthy = np.asarray(F.faulty_gms_at(cfg, [], tau, opts)[0])
    ok = np.abs(healthy / np.interp(tau % 1, np.linspace(0, 1, 1178, endpoint=False),
                                    np.loadtxt(REF / "s17_38_gms_one_mesh_cycle_tip_relief_on.csv",
                                               delimiter=",", skiprows=1)[:, 1]) - 1) < 0.02
    ok &= ~CF.jump_mask(G, 1178) & ~CF.jump_mask(kept, 1178) & ~CF.jump_mask(lost, 1178)     # engagement steps
    assert np.all(G[ok] >= 0.98 * lost[ok]) and np.all(G[ok] <= 1.02 * kept[ok])
    assert np.min(lost / healthy) < 0.6 < np.min(G / healthy)


def test_breakage_beam_and_slices_against_the_reference_pair_stiffness():
    """The faulted pair's stiffness past the tip-loss edge, relative to the healthy pair
    (k_faulty / k_healthy of pair 0, the gear's tooth 0): the group's wide beam
    (model="beam": Hertz and both fillets at the remaining contact width, the beam
    integrals at W_x(x)) reproduces the reference's `_keq_faulty.csv`; gearjax's
    independent slices keep exactly the remaining width's share W_x(x_c) / W."""
    cfg, opts = get_preset(PRESET), gms_options_for(PRESET)
    pair = cfg.to_runtime()
    ref = np.loadtxt(REF / "s17_38_fault_tooth_breakage_keq_faulty.csv", delimiter=",")
    one = np.loadtxt(REF / "s17_38_keq_single_pair_tip_relief_on.csv", delimiter=",", skiprows=1)
    q = np.array([0.605, 0.65, 0.7, 0.8, 0.9])        # fractions of the contact; the edge is at 0.6005
    r_ref = np.interp(q, np.linspace(0.0, 1.0, ref.size), ref) / np.interp(q, one[:, 0], one[:, 1])
    tau = q * float(pair.eps_alpha)
    kp = np.asarray(F.single_pair_stiffness(pair, F.stiffness_table(pair, opts), jnp.asarray(q), opts,
                                            F.n_slices_for(cfg, opts)))
    ratio = {}
    for model in ("beam", "slices"):
        f = F.ToothBreakage(height_mm=5, extent_mm=12, tip_loss_mm=3, model=model)
        k, h, _ = (np.asarray(a) for a in F.faulty_gms_at(cfg, [f], tau, opts))
        ratio[model] = 1.0 + (k - h) / kp
    # beam: 0.7545 just past the edge as the reference; measured within 0.1 % at every point
    np.testing.assert_allclose(ratio["beam"], r_ref, rtol=2e-3)
    # slices: W_x(x_c) / W, the cut z_cut = extent (x_c - (x_tip - height)) / height
    geo = F._wheel_geometry(pair, "gear", opts, 2049)
    x_c = np.interp(q, np.asarray(geo["lam"]), np.asarray(geo["x"]))
    share = 1.0 - np.clip(12.0 * (x_c - (float(geo["x_tip"]) - 5e-3)) / 5.0, 0.0, 12e-3) / 15e-3
    np.testing.assert_allclose(ratio["slices"], share, rtol=2e-3)
    assert ratio["slices"][0] == pytest.approx(0.68, abs=0.01) and ratio["beam"][0] > 0.75


def test_through_face_bgu_displacement_against_the_reference_force():
    """contact="bgu": the reference's through-face displacement force (the short signal's
    column 4): -h (1 - cos) / 2 times the whole mesh stiffness over the pair's crossing of
    the cut; its peak and its length in mesh cycles."""
    cfg, opts = get_preset(PRESET), gms_options_for(PRESET)
    pair = cfg.to_runtime()
    sig = np.fromfile(REF / "s17_38_fault_through_face_signal_short.f32", "<f4").reshape(-1, 4).astype(float)
    f_ref = sig[:, 3]
    on = np.nonzero(f_ref[: int(258_400 / (40 * 17 / 38))])[0]    # the first gear revolution's window
    len_ref = (on[-1] - on[0] + 1) / 258_400 * 40 * 17              # [mesh cycles]
    fault = CF.reference_fault("s17_38_fault_through_face")
    h, la, lb = F.through_bgu_displacement(pair, fault, opts)
    assert float(h) * 1e3 == pytest.approx(0.1652, rel=0.01)        # 0.1661 mm; the reference's 0.1652 (its code)
    ea = float(pair.eps_alpha)
    assert float(lb - la) * ea == pytest.approx(len_ref, abs=2 * 40 * 17 / 258_400)   # within 2 samples
    tau = np.linspace(0.0, 2.0, 8001)
    force = np.asarray(F.faulty_gms_at(cfg, [fault], tau, opts)[2])
    assert force.min() == pytest.approx(f_ref.min(), rel=0.01)        # -26.65 kN against -26.48 kN
    assert np.all(force[(tau < float(la) * ea) | (tau > float(lb) * ea)] == 0.0)


# ------------------------------------------------------------------ vibration against the group's model
# 0.25 s against the short copies (the reference's record length: compare like with like),
# after gearjax's settle of 0.25 s = 8.2 decay times of the slowest mode (104.9 Hz at
# zeta 0.05: 30 ms), the script's constants; faulted gear tooth 170 mod 38 = 18, so it
# engages at the record's start as the reference's. The four cases cannot share one
# compiled program: destruction and the through face carry a displacement force
# (FaultForce), the through face its turning line of action (MeshData.angle, ...): other
# pytree structures; missing and breakage share theirs (same structure, shapes and static
# fields: one compile). Tolerances per case: the achieved relative errors (measured on
# this code; vrt RMS / hrz RMS / vrt kurtosis) x 1.5-2, rounded up:
#   missing      -5.67 / -5.67 / +3.32 %  -> 10 / 10 / 6 %
#   breakage     +0.91 / +0.91 / +1.46 %  -> 1.5 / 1.5 / 2.5 %   (model="beam")
#   destruction  -0.71 / -0.71 / +0.069 % -> 1.2 / 1.2 / 0.13 %
#   through face +2.61 / +2.10 / +1.57 %  -> 4.5 / 3.5 / 2.5 %   (contact="bgu")
# (before: 10 / 10 / 20 % for every case); the displacement forces looked up by the
# nominal phase, the preset's convention (docs/faults.md).
VIB_TOL = {"s17_38_fault_missing_tooth": (0.10, 0.10, 0.06), "s17_38_fault_tooth_breakage": (0.015, 0.015, 0.025),
           "s17_38_fault_tooth_destruction": (0.012, 0.012, 0.0013),
           "s17_38_fault_through_face": (0.045, 0.035, 0.025)}


@pytest.mark.parametrize("case", list(VIB_TOL))
def test_faulty_vibration_against_reference(case):
    r = CF.vibration(case, REF, True, {})
    t_v, t_h, t_k = VIB_TOL[case]
    assert abs(r["rms_vrt_rel_err"]) < t_v and abs(r["rms_hrz_rel_err"]) < t_h, r
    assert abs(r["kurtosis_rel_err"]) < t_k, r
    assert r["kurtosis_vrt"] > 20          # the fault's impacts, not the healthy 4.1


# ------------------------------------------------------------------ helical band (paper mode)
def test_helical_band_window_follows_contact_lines():
    """khk, paper mode: a spall over the band [z0, z1] of the face on pinion tooth 0 lowers
    the GMS exactly while one of the band's slices has its contact point in the spall:
    the leading slice's path position lam_lead in (lam_s + r z0/W, lam_e + r z1/W)
    (Table 1: slice n lags the leading slice by n W_slice / W_max, r = eps_beta/eps_alpha)."""
    cfg = get_preset("khk")
    opts = GMSOptions(method=PaperGMS(slice_width_um=100.0))
    pair = cfg.to_runtime()
    z0, z1 = 4.0, 8.0
    f = F.FaceFault(wheel="pinion", tooth=0, start=0.3, end=0.6, depth_coef=0.5, band_mm=(z0, z1))
    n = 4000
    tau = np.arange(int(4 * n)) / n
    k, h, _ = (np.asarray(a) for a in F.faulty_gms_at(cfg, [f], tau, opts, n_strips=200))
    low = np.nonzero(h - k > 1e-3 * h)[0]
    geo = F._wheel_geometry(pair, "pinion", opts, 2049)
    span = geo["x_tip"] - geo["x_first"]
    lam_s = float(F._lam_at(geo, "pinion", geo["x_first"] + 0.3 * span))
    lam_e = float(F._lam_at(geo, "pinion", geo["x_first"] + 0.6 * span))
    ea, r, W = float(pair.eps_alpha), float(pair.eps_beta / pair.eps_alpha), 20.0
    ws_lam = 0.1 / W * r            # one slice in lam
    start, end = ea * (lam_s + r * z0 / W), ea * (lam_e + r * z1 / W)
    assert abs(tau[low[0]] - start) < ea * (ws_lam + 1e-3)
    assert abs(tau[low[-1]] - end) < ea * (ws_lam + 1e-3)
    assert len(np.unique(np.diff(low))) == 1          # one window
    # the window is longer than the spall's own span by the band's helix lag
    assert (tau[low[-1]] - tau[low[0]]) - ea * (lam_e - lam_s) == pytest.approx(ea * r * (z1 - z0) / W,
                                                                                abs=2 * ea * ws_lam + 2e-3)


# ------------------------------------------------------------------ simulator: multi-period table
def test_bgu_through_face_turns_the_line_of_action_and_stays_out_of_the_modal_solver():
    """contact="bgu": the stiffness's line of action turns over the faulted pair's crossing
    of the cut (0 outside; at the middle it jumps from +L(R_s) - L(R_m) to L(R_e) - L(R_m),
    about +7.1 / -9.4 deg on 17:38, the reference's 10.6..27.1 deg), its direction is
    h0 at alpha_t + d; the modal solver and the datasets refuse it by name."""
    from gearjax.datasets.fault_axis import parse_faults
    from gearjax.dynamics.modal import ModalSolver
    from gearjax.dynamics.simulate import Simulator

    cfg, opts = get_preset(PRESET), gms_options_for(PRESET)
    pair = cfg.to_runtime()
    fault = CF.reference_fault("s17_38_fault_through_face")
    h, la, lb = F.through_bgu_displacement(pair, fault, opts)
    ea = float(pair.eps_alpha)
    tau = np.linspace(0.0, 38.0, 38 * 400, endpoint=False)
    d = np.rad2deg(np.asarray(F.bgu_line_of_action(cfg, [fault], tau, opts)))
    inside = (tau > float(la) * ea) & (tau < float(lb) * ea)
    assert np.all(d[~inside] == 0.0)
    mid = 0.5 * float(la + lb) * ea
    before, after = d[(tau < mid) & inside][-1], d[(tau > mid) & inside][0]
    assert 6.5 < before < 7.5 and -10.0 < after < -9.0
    assert F.bgu_line_of_action(cfg, [F.FaceFault(depth_coef=0.5, contact="kept")], tau, opts) is None
    with pytest.raises(ValueError, match="cannot be combined with a root crack"):
        F.check_faults(cfg, [fault, F.RootCrack(depth_mm=0.5)])
    sim = Simulator(get_train(PRESET), fs_hz=20_000.0, duration_s=0.01, settle_s=0.005, channels=("vertical",),
                    faults=[fault])
    m = sim.system.meshes[0]
    a = float(pair.alpha_t)
    t_in = round(0.5 * (float(la) * ea + mid) * 512) / 512          # a node of the simulator's table
    hr = np.asarray(m.stiffness_direction(t_in))
    names = sim.system.dof_names
    dg = float(F.bgu_line_of_action(cfg, [fault], jnp.asarray([t_in]), opts)[0])
    ix, iy, it = (names.index(n) for n in ("x_gear", "y_gear", "theta_gear"))
    h0 = np.asarray(m.h0)
    assert hr[ix] / hr[iy] == pytest.approx(h0[ix] / h0[iy] * np.tan(a + dg) / np.tan(a), rel=1e-6)
    assert hr[it] == h0[it]
    with pytest.raises(ValueError, match="contact = 'bgu'"):
        ModalSolver(sim)
    with pytest.raises(ValueError, match=r"faults\[1\].contact = 'bgu'"):
        parse_faults(["healthy", "through:start=0.2,end=0.8,depth_coef=0.5,contact=bgu"], [PRESET])


def test_simulator_faulty_table_periodic_and_healthy_unchanged():
    from gearjax.dynamics.simulate import Simulator

    train = get_train(PRESET)
    kw = dict(fs_hz=50_000.0, duration_s=0.01, settle_s=0.005, channels=("vertical",))
    healthy = Simulator(train, **kw)
    faulty = Simulator(train, faults=[F.MissingTooth(tooth=5)], **kw)
    m0, m1 = healthy.system.meshes[0], faulty.system.meshes[0]
    assert m0.n_periods == 1 and m1.n_periods == 38 and m1.gms.shape[-1] == 38 * m0.gms.shape[-1]
    tau = jnp.linspace(0.0, 3.0, 301)
    # away from tooth 5's pair the table is the healthy one, periodic over 38 meshes
    np.testing.assert_allclose(np.asarray(m1.stiffness(tau + 10.0)), np.asarray(m0.stiffness(tau)), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(m1.stiffness(tau + 38.0 * 3 + 10.0)), np.asarray(m1.stiffness(tau + 10.0)),
                               rtol=1e-6)
    assert float(m1.stiffness(jnp.asarray(5.5))) < 0.75 * float(m0.stiffness(jnp.asarray(0.5)))
    assert faulty.fault_forces == (None,)


# ------------------------------------------------------------------ differentiable severity
# The four sizes, one component each of ONE compiled program over a vector of relative size
# changes s (4,): component i scales size i only, so its RMS depends on s_i alone and the
# gradient of their sum is the Jacobian's diagonal (per-component AD); the finite
# differences move all four at once, each component seeing only its own.
SEVERITY = [
    (F.FaceFault(tooth=3, start=0.2, end=0.6, depth_um=80.0, band_mm=(0.0, 6.0)), "end"),       # spall length
    (F.FaceFault(tooth=3, start=0.2, end=0.6, depth_um=80.0, band_mm=(0.0, 6.0)), "depth_um"),
    (F.ToothBreakage(tooth=3, height_mm=4.0, extent_mm=7.0), "extent_mm"),
    (F.RootCrack(tooth=3, depth_mm=1.5, angle_deg=45.0), "depth_mm"),
]


@functools.lru_cache(maxsize=None)
def _severity_program():
    """The jitted value_and_grad of sum(rms(s)) with rms(s) (4,) as its aux: the vertical
    RMS with each component's size scaled by (1 + s_i). Values and gradient share the one
    program (FD needs the same rounding; a separate forward program would only add its
    compile)."""
    from gearjax.dynamics.simulate import Simulator

    cfg, opts = get_preset(PRESET), GMSOptions(path="reference", load_angle="pressure")
    train = get_train(PRESET, gms=opts)
    for fault, _ in SEVERITY:
        F.check_faults(cfg, [fault])
    # one simulator for all four (each fault on gear tooth 3: the same 38-period table and
    # structure); its linear split held at its own table's mean, the tables swapped in
    sim = Simulator(train, fs_hz=50_000.0, duration_s=0.006, settle_s=0.002, channels=("vertical",),
                    faults=[SEVERITY[-1][0]], n_phase=128)
    m = sim.system.meshes[0]
    sim = eqx.tree_at(lambda s: s.system.meshes[0].k_lin, sim, jnp.mean(m.gms), is_leaf=lambda x: x is None)
    tau = jnp.arange(m.gms.shape[-1], dtype=jnp.float64) / 128

    def rms(s):
        tables = []
        for i, (fault, field) in enumerate(SEVERITY):
            f = F.with_sizes(fault, **{field: getattr(fault, field) * (1.0 + s[i])})
            tables.append(F.faulty_gms_at(cfg, [f], tau, opts, n_fine=513, n_strips=8, validate=False)[0])

        def one(g):
            return jnp.std(eqx.tree_at(lambda q: q.system.meshes[0].gms, sim, g)(40.0, 10.0)[0])
        return jax.vmap(one)(jnp.stack(tables))

    def total(s):
        r = rms(s)
        return jnp.sum(r), r
    return jax.jit(jax.value_and_grad(total, has_aux=True))


@pytest.fixture(scope="module")
def severity_gradients():
    """(rms(0) (4,), AD gradient (4,), Richardson FD (4,)), computed once: the FD steps per
    component in the same four evaluations (component i sees only its own step)."""
    from _fd import richardson

    vg = _severity_program()
    (_, r0), g_ad = vg(jnp.zeros(len(SEVERITY)))
    h = np.array([FD_STEP[fld] for _, fld in SEVERITY])
    g_fd = richardson(lambda t: np.asarray(vg(jnp.asarray(t * h))[0][1]), 1.0) / h
    return np.asarray(r0), np.asarray(g_ad), g_fd


# Relative size steps of the Richardson FD (h and h/2, tests/_fd.py) and the tolerances,
# from the achieved |AD / FD - 1| (measured): the GMS is piecewise smooth in the spall's
# end (cell-average masks), so the FD must not straddle a kink: at 5e-5 / 7e-5 / 1e-4 /
# 1.5e-4 it gave 9e-8 / 3e-5 / 3.4e-6 / 2.5e-4; at 1e-4, 3.4e-6 in one run and 7.1e-6 in a
# clean clone's (-n 3) run, the kinks nearby make it vary with round-off: 1.5e-5 (2x the
# worst seen). The depth is smooth, and its FD is round-off-limited at small steps (3.5e-5
# at 1e-4, 4e-7..8e-7 at 2e-3..5e-3): at 1e-2, 9.3e-8. Extent 1.0e-8 at 1e-4. Those two at
# the 1e-6 floor (the FD's round-off on other CPUs; issue 37 asked 1e-4). The crack depth:
# 3.8e-8 when the cracked section began at the root; cracked from the base circle up (the
# section's lower edge fixed, its upper edge g_c moving with the depth) 1.5e-6: 3e-6 (2x).
FD_STEP = {"end": 1e-4, "depth_um": 1e-2, "extent_mm": 1e-4, "depth_mm": 1e-4}
FD_TOL = {"end": 1.5e-5, "depth_um": 1e-6, "extent_mm": 1e-6, "depth_mm": 3e-6}


@pytest.mark.parametrize("i", range(len(SEVERITY)), ids=[f"{type(f).__name__}.{fld}" for f, fld in SEVERITY])
def test_severity_gradient_matches_finite_differences(severity_gradients, i):
    r0, g_ad, g_fd = severity_gradients
    field = SEVERITY[i][1]
    assert abs(g_ad[i]) > 1e-6 * r0[i]          # the size matters
    assert g_ad[i] == pytest.approx(g_fd[i], rel=FD_TOL[field]), (field, g_ad[i], g_fd[i])


# ------------------------------------------------------------------ CLI
def test_cli_gms_fault(tmp_path):
    import json

    from typer.testing import CliRunner

    from gearjax.cli.app import app, register_commands

    register_commands()
    csv = tmp_path / "g.csv"
    r = CliRunner().invoke(app, ["gms", "--preset", "bgu_spur_17_38", "--n-points", "64", "--fault",
                                 "missing:wheel=gear,tooth=2", "--out", str(csv), "--json"])
    assert r.exit_code == 0, r.output
    res = json.loads(r.output)
    assert res["n_periods"] == 38 and res["faulted_mesh_cycles"][0] == pytest.approx(2.0, abs=1 / 64)
    a = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert a.shape == (38 * 64, 4) and np.all(a[:, 1] <= a[:, 2] * (1 + 1e-6))


@pytest.mark.parametrize("args, word", [
    (["gms", "--fault", "pit:tooth=1"], "unknown"),
    (["gms", "--preset", "bgu_spur_17_38", "--fault", "missing:tooth=40"], "tooth"),
    (["gms", "--preset", "bgu_spur_17_38", "--fault", "spall:depth_um=40,band_mm=3:20"], "band_mm"),
    (["simulate", "--preset", "bgu_spur_17_38", "--fault", "breakage:height_mm=-1"], "height_mm"),
    (["simulate", "--preset", "bgu_spur_17_38", "--fault", "spall:start=0.9,end=0.1,depth_um=5,band_mm=0:1"],
     "end"),
])
def test_cli_bad_fault_exits_2_with_one_line(args, word, capsys):
    from gearjax.cli.app import main

    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error:") and word in err


def test_cli_simulate_fault(capsys):
    import json

    from gearjax.cli.app import main

    args = ["simulate", "--preset", "bgu_spur_17_38", "--duration-s", "0.02", "--settle-s", "0.01", "--grade", "0",
            "--json"]
    assert main(args) == 0
    healthy = json.loads(capsys.readouterr().out)
    assert main(args + ["--fault", "missing:wheel=pinion,tooth=0"]) == 0
    faulty = json.loads(capsys.readouterr().out)
    assert faulty["faults"] == ["missing:wheel=pinion,tooth=0"]
    # 0.02 s holds 13.6 meshes: the missing pinion tooth meets the gear once, and raises the RMS
    assert faulty["rms_g"]["vertical"] > 1.5 * healthy["rms_g"]["vertical"]


def test_compare_bgu_fault_case_keys(capsys):
    """gearjax.reference.bgu runs the fault cases with the same JSON keys as the others."""
    import json

    cb = CB
    assert set(cb.FAULTS) == set(CF.CASES) and not cb.NOT_EXPRESSIBLE
    assert cb.main(["--json", "--short", "--case", "s17_38_fault_missing_tooth", "--ref-dir", str(REF)]) == 0
    e = json.loads(capsys.readouterr().out)["cases"]["s17_38_fault_missing_tooth"]
    assert set(cb.KEYS) <= set(e)
    # achieved: vrt RMS -5.67 % (VIB_TOL's 10 %), GMS maximum -0.029 % against the summary's
    # (was 1 %: 35x; now 0.05 %, 1.7x), minimum exactly 0 as the reference's
    assert abs(e["rms_vrt_rel_err"]) < 0.10 and abs(e["gms_max_rel_err"]) < 5e-4
    assert e["gms_min_N_per_m"] == pytest.approx(0.0, abs=1e3) and e["ref_gms_min_N_per_m"] == 0


# ------------------------------------------------------------------ root crack
def test_root_crack_lowers_the_single_pair_stiffness_monotonically():
    """Cracked section (Wu, Zuo & Parey 2008): the faulted pair's stiffness falls with the
    crack depth, most where the contact is high on the cracked tooth (longest lever arm);
    a crack front varying across the face lies between its end depths."""
    cfg, opts = get_preset(PRESET), gms_options_for(PRESET)
    tau = np.linspace(0.05, 1.55, 61)
    h = np.asarray(F.faulty_gms_at(cfg, [], tau, opts)[0])
    drops = []
    for q in (0.5, 1.0, 2.0, 3.0):
        k = np.asarray(F.faulty_gms_at(cfg, [F.RootCrack(depth_mm=q, angle_deg=45.0)], tau, opts, n_strips=4)[0])
        drops.append(h - k)
    drops = np.array(drops)
    assert np.all(drops > 0) and np.all(np.diff(drops, axis=0) > 0)
    # the gear's contact starts at its tip (tau = 0): the crack matters most there
    assert drops[-1][0] > drops[-1][-1]
    # the same 4 strips as above (their depths, 0.69-1.81 mm, lie between the end depths; a
    # front ignoring depth_end_mm would give drops[0] exactly): no second set of programs
    lin = np.asarray(F.faulty_gms_at(cfg, [F.RootCrack(depth_mm=0.5, angle_deg=45.0, depth_end_mm=2.0)], tau, opts,
                                     n_strips=4)[0])
    assert np.all(h - lin > drops[0]) and np.all(h - lin < drops[2])
