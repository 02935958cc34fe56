"""Gear mesh stiffness: the spur limit against the group's model, anchors, phases,
convergence and gradients."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gearjax.presets import get_preset, gms_options_for
from gearjax.mesh.gms import gms_cycle
from gearjax.mesh.stiffness import GMSOptions, PaperGMS, StiffnessTable, gms_method, hertz_stiffness_per_width, mesh_stiffness, single_pair_stiffness, stiffness_table


def _load(ref_dir, name):
    return np.loadtxt(ref_dir / name, delimiter=",", skiprows=1)


def _double_fraction(k):
    return float(np.mean(k > 0.5 * (k.min() + k.max())))


@pytest.mark.parametrize("relief", ["on", "off"])
def test_spur_limit_against_group_model(ref_dir, relief):
    """bgu_spur_17_38 against the group's public spur model (shared/reference/bgu-spur).

    With the reference's own conventions (preset default: contact radius running linearly
    in time on each wheel, force components at the constant 20 deg pressure angle, its
    fillet and its 'depth from the relief edge' tip relief) the curve agrees to 0.1 %.

    With gearjax's physical defaults (uniform motion along the line of action, local
    load angle) the mean is about +9.7 % higher, min +10.6 %, max +9.8 %: the reference
    spreads its profile points (uniform along the tooth axis) linearly over the contact
    duration, so it dwells longer near the pinion root and the gear tip, where the pair
    is most compliant (model notes Sec. 5). That difference is asserted separately below.
    """
    ref = _load(ref_dir, f"s17_38_gms_one_mesh_cycle_tip_relief_{relief}.csv")
    cfg = get_preset("bgu_spur_17_38", tip_relief=(relief == "on"))
    assert cfg.summary()["transverse_contact_ratio"] == pytest.approx(1.609100, rel=5e-3)
    tau, k = gms_cycle(cfg, gms_options_for("bgu_spur_17_38"), len(ref))
    k = np.asarray(k)
    r = ref[:, 1]
    assert k.mean() == pytest.approx(r.mean(), rel=0.03)
    assert k.min() == pytest.approx(r.min(), rel=0.05)
    assert k.max() == pytest.approx(r.max(), rel=0.05)
    assert abs(_double_fraction(k) - _double_fraction(r)) < 0.02
    # pointwise, on the same mesh-cycle grid
    ki = np.interp(ref[:, 0], np.asarray(tau), k, period=1.0)
    assert np.max(np.abs(ki / r - 1)) < 0.005


def test_spur_single_pair_against_group_model(ref_dir):
    ref = _load(ref_dir, "s17_38_keq_single_pair_tip_relief_on.csv")
    cfg = get_preset("bgu_spur_17_38")
    pair = cfg.to_runtime()
    table = stiffness_table(pair, gms_options_for("bgu_spur_17_38"))
    k = np.asarray(table.value(jnp.asarray(ref[:, 0])) * pair.width)
    assert np.max(np.abs(k / ref[:, 1] - 1)) < 0.005


def test_physical_defaults_vs_reference_mapping(ref_dir):
    """The physical mapping raises the spur GMS by the dwell effect described above:
    between +5 % and +15 % on the mean, and the double-contact fraction is unchanged."""
    ref = _load(ref_dir, "s17_38_gms_one_mesh_cycle_tip_relief_on.csv")
    _, k = gms_cycle(get_preset("bgu_spur_17_38"), GMSOptions(), len(ref))
    k = np.asarray(k)
    ratio = k.mean() / ref[:, 1].mean()
    assert 1.05 < ratio < 1.15
    assert abs(_double_fraction(k) - _double_fraction(ref[:, 1])) < 0.02


def test_ross_anchor():
    """ROSS (petrobras/ross) 62:62 pair.

    The contact ratio 1.78978 and the Hertz stiffness 3.55587e9 N/m are reproduced.
    The anchor's 4.0966e8 N/m is NOT a potential-energy mean: it is ROSS's empirical
    scalar eps * W * E / 18 (= 1.78978 * 0.02 * 206e9 / 18). ROSS's own potential-energy
    curve for this pair (trochoid cutter fillet, its theta_f = 0.0457 rad) has a mean of
    3.737e8 N/m (re-derived from its formulas). gearjax gives 3.54e8 N/m: its tooth has no
    fillet when the root circle lies above the base circle (as in the group's model), so
    its root is thinner (theta_f = 0.0373 rad). We assert within 10 % of ROSS's
    potential-energy mean, and record the ratio to the empirical anchor (0.86).
    """
    cfg = get_preset("ross_62_62")
    pair = cfg.to_runtime()
    assert float(pair.eps_alpha) == pytest.approx(1.78978, rel=1e-3)
    assert float(hertz_stiffness_per_width(pair) * pair.width) == pytest.approx(3.55587e9, rel=5e-3)
    _, k = gms_cycle(cfg, GMSOptions(), 512)
    mean = float(np.mean(k))
    assert mean == pytest.approx(3.737e8, rel=0.10)
    assert 0.80 < mean / 4.0966e8 < 0.90


def test_khk_iso_band_and_periodicity():
    cfg = get_preset("khk")
    tau, k = gms_cycle(cfg, GMSOptions(), 512)
    k = np.asarray(k)
    per_width = k.mean() * 1e-6 / cfg.face_width_mm       # N/(mm um)
    assert 10.0 <= per_width <= 25.0                       # ISO 6336-1 c_gamma band
    # continuity across the period boundary (helical: no jump at engagement)
    pair = cfg.to_runtime()
    table = stiffness_table(pair)
    end = mesh_stiffness(pair, table, jnp.array([1.0 - 1e-9, 0.0, 2.0 + 0.3]), n_pairs=5)
    assert float(end[0]) == pytest.approx(float(end[1]), rel=1e-6)
    assert float(end[2]) == pytest.approx(float(np.interp(0.3, np.asarray(tau), k)), rel=1e-3)


@pytest.mark.parametrize("mode", ["smooth", "paper"])
def test_single_pair_phases_table1(mode):
    """With a constant k' the pair stiffness is W_loaded * k': it must rise linearly for
    min(eps_a, eps_b) mesh periods (growth), stay flat for |eps_a - eps_b| (constant,
    whole face or whole profile in contact), and fall for min(eps_a, eps_b) (shrinkage):
    the durations of Table 1 with W_max = W eps_a / eps_b."""
    cfg = get_preset("khk")
    pair = cfg.to_runtime()
    ea, eb = float(pair.eps_alpha), float(pair.eps_beta)
    kc = 1e10
    n = 65
    table = StiffnessTable(k=jnp.full(n, kc), K=jnp.linspace(0, kc, n))
    t = np.linspace(-0.2, ea + eb + 0.2, 2001)             # mesh periods since engagement
    opts = GMSOptions(method=gms_method(mode, 15.0 if mode == "paper" else None))
    ns = int(20e-3 / 15e-6)
    k = np.asarray(single_pair_stiffness(pair, table, jnp.asarray(t / ea), opts, ns))
    W = cfg.face_width_mm * 1e-3
    g = min(ea, eb)
    expect = kc * W * np.clip(np.minimum.reduce([t / g, np.ones_like(t), (ea + eb - t) / g]), 0, None)
    tol = 2 * 15e-6 * kc if mode == "paper" else 1e-6 * kc * W
    assert np.max(np.abs(k - expect)) <= tol
    assert k[t < 0].max() == 0 and k[t > ea + eb].max() == 0


def test_helix_zero_is_spur_in_both_modes():
    cfg = get_preset("khk", helix_angle_deg=0.0)
    _, ks = gms_cycle(cfg, GMSOptions(sampling="point"), 256)     # the paper mode samples points
    _, kp = gms_cycle(cfg, GMSOptions(method=PaperGMS(slice_width_um=100.0)), 256)
    np.testing.assert_allclose(np.asarray(kp), np.asarray(ks), rtol=1e-6)
    # spur: steps between single and double contact, double fraction eps_alpha - 1
    ea = cfg.summary()["transverse_contact_ratio"]
    assert _double_fraction(np.asarray(ks)) == pytest.approx(ea - 1, abs=0.01)
    # and the smooth helical GMS tends to it continuously as beta -> 0 (away from the
    # engagement instant tau = 0, where the spur curve jumps)
    tau = jnp.arange(256) / 256 + 0.5 / 256
    k0 = [mesh_stiffness(p, stiffness_table(p), tau, n_pairs=4)
          for p in (cfg.to_runtime(), cfg.replace(helix_angle_deg=1e-4).to_runtime())]
    assert np.max(np.abs(np.asarray(k0[1]) - np.asarray(k0[0]))) / np.mean(k0[0]) < 1e-3


def test_convergence_paper_and_smooth():
    """Sec. 3.2: paper-mode error under 1 % at 15 um, falling at least as fast as first
    order in the slice width (a Riemann sum of Table-1 slices: ratio of errors >= 0.7 x
    ratio of widths per refinement); smooth mode under 0.1 % with a 17-point k' table."""
    cfg = get_preset("khk")
    fine = dict(n_table=4097)
    _, ref = gms_cycle(cfg, GMSOptions(**fine), 256)
    ref = np.asarray(ref)
    err = lambda k: np.max(np.abs(np.asarray(k) - ref)) / ref.mean()
    widths = (1000.0, 100.0, 15.0)
    errs = [err(gms_cycle(cfg, GMSOptions(method=PaperGMS(slice_width_um=w), **fine), 256)[1]) for w in widths]
    assert errs[2] < 0.01
    for i in range(2):
        assert errs[i] / errs[i + 1] >= 0.7 * widths[i] / widths[i + 1]
    assert err(gms_cycle(cfg, GMSOptions(n_table=17), 256)[1]) < 1e-3


def _mean_gms(beta_rad, width_m, cfg):
    pair = cfg.to_runtime()
    pair = jax.tree_util.tree_map(lambda x: x, pair)
    pair = eqx_set(pair, beta=beta_rad, width=width_m)
    table = stiffness_table(pair)
    tau = jnp.arange(128) / 128
    return jnp.mean(mesh_stiffness(pair, table, tau, n_pairs=5))


def eqx_set(pair, **kw):
    import equinox as eqx

    for k, v in kw.items():
        pair = eqx.tree_at(lambda p: getattr(p, k), pair, v)
    return pair


def test_gradients_smooth_mode():
    cfg = get_preset("khk")
    b0, w0 = math.radians(21.5), 0.02
    f = jax.jit(lambda b, w: _mean_gms(b, w, cfg))
    gb, gw = jax.grad(f, argnums=(0, 1))(b0, w0)
    hb, hw = 1e-5, 1e-7
    fdb = (f(b0 + hb, w0) - f(b0 - hb, w0)) / (2 * hb)
    fdw = (f(b0, w0 + hw) - f(b0, w0 - hw)) / (2 * hw)
    assert float(gb) == pytest.approx(float(fdb), rel=1e-4)
    assert float(gw) == pytest.approx(float(fdw), rel=1e-4)
    assert abs(float(gb)) > 0 and float(gw) > 0


def test_vmap_over_geometries():
    cfgs = [get_preset("khk", helix_angle_deg=b) for b in (10.0, 20.0, 30.0)]
    pairs = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *[c.to_runtime() for c in cfgs])
    tau = jnp.arange(64) / 64
    f = jax.jit(jax.vmap(lambda p: mesh_stiffness(p, stiffness_table(p), tau, n_pairs=5)))
    kv = np.asarray(f(pairs))
    for i, c in enumerate(cfgs):
        _, k1 = gms_cycle(c, GMSOptions(sampling="point"), 64)
        np.testing.assert_allclose(kv[i], np.asarray(k1), rtol=1e-6)


def test_bad_gms_options():
    with pytest.raises(ValueError, match="slice_width_um"):
        PaperGMS(slice_width_um=0.0)
    with pytest.raises(ValueError, match="slice_width_um"):
        gms_method("smooth", 15.0)                 # smooth mode has no slices: an error, not ignored
    with pytest.raises(ValueError, match="slice_width_um"):
        gms_cycle(get_preset("khk"), GMSOptions(method=PaperGMS(slice_width_um=30000.0)))
    with pytest.raises(ValueError, match="method"):
        GMSOptions(method="exact")
    with pytest.raises(ValueError, match="mode"):
        gms_method("exact")


@pytest.mark.parametrize("name,overrides", [("khk", dict(tip_relief=True)), ("khk", dict(helix_angle_deg=0.0))])
def test_cell_table_is_the_mean_of_the_gms_over_each_cell(name, overrides):
    """`sampling="cell"` (the smooth mode's default): table value j is the mean of the GMS
    over tau in [(j - 1/2) / n, (j + 1/2) / n], against a 4000-point midpoint rule per cell.
    Helical (kinks only): 4e-12 achieved, asserted at 1e-8 of the mean GMS. Spur: the
    midpoint rule's own error at a pair's entry step is at most (step) / 4000, and the
    point sample differs from the mean by up to the whole step."""
    from gearjax.mesh.stiffness import default_n_pairs, mesh_stiffness_cells

    cfg = get_preset(name, **overrides)
    pair, opts = cfg.to_runtime(), GMSOptions()
    assert opts.table_sampling == "cell"
    n_pairs = default_n_pairs(float(pair.eps_gamma)) + 1
    table = stiffness_table(pair, opts)
    n, m = 64, 4000
    cells = np.asarray(mesh_stiffness_cells(pair, table, n, n_pairs))
    np.testing.assert_allclose(cells, np.asarray(gms_cycle(cfg, opts, n)[1]), rtol=1e-12)
    tau = (np.arange(n)[:, None] + (np.arange(m) + 0.5)[None, :] / m - 0.5) / n
    mean = np.asarray(mesh_stiffness(pair, table, jnp.asarray(tau), opts, n_pairs)).mean(1)
    point = np.asarray(gms_cycle(cfg, GMSOptions(sampling="point"), n)[1])
    step = np.max(np.abs(np.diff(np.asarray(gms_cycle(cfg, GMSOptions(sampling="point"), 4096)[1]))))
    err = np.max(np.abs(cells - mean))
    if overrides.get("helix_angle_deg") == 0.0:
        assert err <= step / m
        assert np.max(np.abs(point - cells)) > 0.1 * step          # a point sample keeps the step whole
    else:
        assert err <= 1e-8 * mean.mean()


def test_cell_table_is_smooth_in_the_geometry():
    """A point-sampled table is kinked in the geometry wherever a contact boundary crosses a
    sample phase; the cell means move continuously. Over module x (1 + u), u in +-2e-3
    (201 points), the mesh harmonics 2 and 3 of the 512-point table leave a quartic fit by
    1.4e-5 / 1.3e-5 of their change over the sweep with cells (asserted: 1e-4) and by
    4e-3 / 1.5e-2 point-sampled (asserted: above 1e-3); and AD = Richardson FD (1e-4) of
    the whole cell table to 1e-5 of its largest derivative for module, helix angle, face
    width and pressure angle (1.4e-6 achieved, pressure angle)."""
    from gearjax.dynamics.traced_geometry import traced_pair
    from gearjax.mesh.stiffness import default_n_pairs, gms_table

    from _fd import richardson

    cfg = get_preset("khk", tip_relief=True)
    n_pairs = default_n_pairs(float(cfg.to_runtime().eps_gamma)) + 1
    names = ("module_mm", "helix_angle_deg", "face_width_mm", "pressure_angle_deg")

    def table(u, opts):                       # u: (4,) relative changes of `names`
        pair = traced_pair(cfg, **{k: getattr(cfg, k) * (1.0 + u[i]) for i, k in enumerate(names)})
        return gms_table(pair, stiffness_table(pair, opts), 512, opts, n_pairs)

    us = np.linspace(-2e-3, 2e-3, 201)
    for opts, ok in ((GMSOptions(), lambda r: r < 1e-4), (GMSOptions(sampling="point"), lambda r: r > 1e-3)):
        F = np.asarray(jax.jit(jax.vmap(lambda u: jnp.abs(jnp.fft.rfft(table(jnp.zeros(4).at[0].set(u), opts))[2:4])))(us))
        for c in range(2):
            fit = np.polyval(np.polyfit(us, F[:, c], 4), us)
            rough = np.sqrt(np.mean((F[:, c] - fit) ** 2)) / np.ptp(fit)
            assert ok(rough), (opts.table_sampling, c + 2, rough)
    f = jax.jit(lambda u: table(u, GMSOptions()))
    ad = np.asarray(jax.jit(jax.jacfwd(f))(jnp.zeros(4)))                   # (512, 4)
    for i, name in enumerate(names):
        fd = richardson(lambda d: np.asarray(f(jnp.zeros(4).at[i].set(d))), 1e-4)
        assert np.max(np.abs(ad[:, i] - fd)) <= 1e-5 * np.max(np.abs(ad[:, i])), name


def test_bad_sampling():
    with pytest.raises(ValueError, match="sampling"):
        GMSOptions(sampling="mean")
    with pytest.raises(ValueError, match="sampling = 'cell' needs method SmoothGMS"):
        GMSOptions(method=PaperGMS(), sampling="cell")
    assert GMSOptions(method=PaperGMS()).table_sampling == "point"
