"""Parabolic lead crowning (gearjax.mesh.crowning): loaded GMS against a closed form,
smooth vs paper mode, load dependence, force balance, dynamics and the CLI."""
import math

import jax.numpy as jnp
import numpy as np
import pytest

from gearjax.cli.app import main
from gearjax.dynamics.simulate import Simulator
from gearjax.mesh.crowning import _mesh_force, crowned_mesh, loaded_mesh
from gearjax.mesh.gms import gms_cycle
from gearjax.mesh.stiffness import GMSOptions, PaperGMS, default_n_pairs, stiffness_table
from gearjax.presets import get_preset, get_train


def _force(cfg, load_nm):
    pair = cfg.to_runtime()
    return load_nm / (float(pair.wheel("gear").r_base) * math.cos(float(pair.beta_b)))


def test_vanishing_crowning_tends_to_the_uncrowned_gms_and_needs_a_load():
    """Crowning of 1e-6 um under 10 N m: every slice is in contact (the gap is far below
    the deflection) and the loaded GMS equals the unloaded one to 1e-5 (the 32-point
    Gauss-Legendre quadrature of the kinked k' table: 1.3e-6 achieved); assembling an
    uncrowned train adds no crowned-mesh data (its GMS stays load-independent)."""
    cfg = get_preset("khk")
    _, k0 = gms_cycle(cfg, GMSOptions(sampling="point"))          # a crowned table is point-sampled
    _, k1 = gms_cycle(cfg.replace(crowning_um=1e-6), load_nm=10.0)
    np.testing.assert_allclose(np.asarray(k1), np.asarray(k0), rtol=1e-5)
    from gearjax.dynamics.assembly import assemble

    assert assemble(get_train("khk")).meshes[0].crown is None
    assert assemble(get_train("khk", crowning_um=1.0)).meshes[0].crown is not None
    with pytest.raises(ValueError, match="load_nm"):
        gms_cycle(cfg.replace(crowning_um=5.0))


def test_spur_paper_mode_matches_smooth():
    """A crowned spur pair in paper mode (every slice at the same profile height, each with
    its gap) agrees with smooth mode pointwise within 4 slice widths / face width."""
    cfg = get_preset("bgu_spur_17_38", crowning_um=20.0)
    ks = np.asarray(gms_cycle(cfg, GMSOptions(), 128, load_nm=10.0)[1])
    kp = np.asarray(gms_cycle(cfg, GMSOptions(method=PaperGMS(slice_width_um=15.0)), 128, load_nm=10.0)[1])
    assert np.max(np.abs(kp / ks - 1)) < 4 * 15e-6 / 15e-3


def test_spur_single_contact_closed_form():
    """Spur pair, one tooth pair in contact, crowning C on both wheels: the gap is
    2 C u^2 (u = 2 z / W in [-1, 1]), so F = W k' (2/3) a delta with a = sqrt(delta / 2C)
    and k_L = W k' a: a = (3 F / (4 k C))^(1/3) with k the unloaded single-pair stiffness.
    Checked pointwise where the unloaded GMS has one pair in contact."""
    C = 20e-6
    cfg = get_preset("bgu_spur_17_38", tip_relief=False, crowning_um=C * 1e6)
    opts = GMSOptions(sampling="point")                 # the crowned table's sampling
    load = 10.0
    _, k = gms_cycle(cfg.replace(crowning_um=0.0), opts, 512)
    _, kl = gms_cycle(cfg, opts, 512, load_nm=load)
    k, kl = np.asarray(k), np.asarray(kl)
    single = k < 0.8 * k.max()                      # single-pair contact (spur: the low plateau)
    assert 0.2 < single.mean() < 0.6
    a = (3 * _force(cfg, load) / (4 * k[single] * C)) ** (1 / 3)
    assert np.all(a < 1)                              # partial contact of the face: the formula applies
    np.testing.assert_allclose(kl[single], k[single] * a, rtol=1e-6)


def test_smooth_and_paper_agree_and_load_dependence():
    """khk, 5 um crowning: smooth and paper (15 um slices) loaded GMS agree on average within
    0.05 % and pointwise within 4 slice widths / face width (0.3 %: each end of the loaded
    band of the contact lines is resolved to a slice in paper mode);
    the loaded GMS grows with the load and equals the uncrowned one once every slice is
    in contact (delta > 2 C at both face ends: 200 N m here)."""
    cfg = get_preset("khk", crowning_um=5.0)
    _, k0 = gms_cycle(cfg.replace(crowning_um=0.0))
    means = [float(np.mean(gms_cycle(cfg, load_nm=t)[1])) for t in (2.0, 10.0, 50.0, 200.0)]
    assert means[0] < means[1] < means[2] < means[3]
    assert means[1] < 0.6 * float(np.mean(k0))
    assert means[3] == pytest.approx(float(np.mean(k0)), rel=1e-6)   # GL quadrature of the kinked k': 8e-9
    ks = np.asarray(gms_cycle(cfg, GMSOptions(), 128, load_nm=10.0)[1])
    kp = np.asarray(gms_cycle(cfg, GMSOptions(method=PaperGMS(slice_width_um=15.0)), 128, load_nm=10.0)[1])
    assert abs(kp.mean() / ks.mean() - 1) < 5e-4
    assert np.max(np.abs(kp / ks - 1)) < 4 * 15e-6 / 20e-3


def test_static_solution_balances_the_load():
    """The loaded deflection delta_0(tau) carries exactly the static mesh force:
    F(delta_0) = F_0 at every phase (Newton converged), and e_c = F_0 - k_L delta_0."""
    cfg = get_preset("khk", crowning_um=8.0)
    pair = cfg.to_runtime()
    opts = GMSOptions(sampling="point")                 # the crowned table's sampling
    cm = crowned_mesh(pair, stiffness_table(pair, opts), opts, default_n_pairs(float(pair.eps_gamma)) + 1, None)
    _, k0 = gms_cycle(cfg.replace(crowning_um=0.0), opts, 256)
    F0 = _force(cfg, 10.0)
    kl, ec = loaded_mesh(cm, F0, jnp.asarray(k0))
    delta0 = (F0 - ec) / kl
    F, K = _mesh_force(cm, jnp.arange(256) / 256, delta0)
    np.testing.assert_allclose(np.asarray(F), F0, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(K), np.asarray(kl), rtol=1e-6)


def test_crowned_dynamics_carry_the_load():
    """A crowned khk simulation: the mean mesh force still equals T / (r_b cos beta_b)
    (the linearised force offset is consistent), and the response differs from the
    uncrowned one (softer, load-dependent mesh)."""
    kw = dict(fs_hz=50_000.0, duration_s=0.05, channels=("mesh_force_0", "vertical"))
    crowned = Simulator(get_train("khk", crowning_um=5.0), **kw).simulate(40.0, 10.0)
    plain = Simulator(get_train("khk"), **kw).simulate(40.0, 10.0)
    F = _force(get_preset("khk"), 10.0)
    assert np.mean(crowned.channels["mesh_force_0"]) == pytest.approx(F, rel=1e-3)
    assert abs(crowned.rms()["vertical"] / plain.rms()["vertical"] - 1) > 0.05


@pytest.mark.parametrize("args, word", [
    (["gms", "--crowning-um", "5"], "load_nm"),
    (["gms", "--load-nm", "10"], "--load-nm"),
    (["gms", "--crowning-um", "-1", "--load-nm", "1"], "crowning_um"),
])
def test_cli_crowning_errors(args, word, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and word in err


def test_cli_gms_crowned(capsys):
    import json

    assert main(["gms", "--crowning-um", "5", "--load-nm", "10", "--n-points", "64", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["crowning_um"] == 5.0 and out["gms_mean_N_per_m"] < 0.6 * 3.5e8
