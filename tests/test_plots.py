"""The figures on synthetic signals (no simulation): the panels exist, the marked mesh
harmonics, sidebands, mesh frequencies, order tracks and the faulted tooth lie where they
should, and the plotted data is in the stated units (shaft orders, dB re 1 g, dB/Hz).
The demo's own figures are checked in tests/test_cli.py::test_demo_fast."""
import numpy as np
import pytest
from matplotlib.collections import LineCollection, PolyCollection, QuadMesh

from gearjax import signals as S
from gearjax.plots import diagnostics as PD
from gearjax.plots import gms as PG
from gearjax.plots import signals as P


def _vlines(ax, color=None):
    """x of the vertical marker lines (axvline: two points at one x) of ax."""
    out = []
    for ln in ax.get_lines():
        x = np.asarray(ln.get_xdata(), float)
        if x.size == 2 and x[0] == x[1] and (color is None or ln.get_color() == color):
            out.append(float(x[0]))
    return sorted(out)


def _curves(ax):
    return [ln for ln in ax.get_lines() if np.asarray(ln.get_xdata()).size > 2]


def _by_title(fig, word):
    axes = [ax for ax in fig.axes if word in ax.get_title()]
    assert len(axes) == 1, [ax.get_title() for ax in fig.axes]
    return axes[0]


def test_order_spectrum_db_marks_and_orders():
    """A tone of 0.5 g at order 20 and a 0.05 g sideband at order 23 (8 revolutions): the
    dB curve peaks at order 20 with 20 log10(0.5) dB, the sideband at 23 with 20 log10(0.05);
    mesh-harmonic lines at 20, 40, 60 (labelled 20, 2x20, 3x20), sidebands at +-1..3."""
    spr, n_rev = 256, 8
    th = np.arange(spr * n_rev) / spr
    x = 0.5 * np.cos(2 * np.pi * 20 * th) + 0.05 * np.cos(2 * np.pi * 23 * th)
    o, a = S.order_spectrum(x, spr)
    ax = P.plot_order_spectrum(o, a, [20, 40, 60], (1.0, None), db=True, order_range=(0, 70))
    assert _vlines(ax, P.MESH_COLOR) == [20.0, 40.0, 60.0]
    assert _vlines(ax, P.INPUT_SB_COLOR) == sorted(m + j for m in (20, 40, 60) for j in (-3, -2, -1, 1, 2, 3))
    (curve,) = _curves(ax)
    ox, oy = (np.asarray(v, float) for v in curve.get_data())
    assert ox.min() > 0                                   # order 0 (the removed mean) not drawn in dB
    assert ox[np.argmax(oy)] == pytest.approx(20.0)
    assert oy.max() == pytest.approx(20 * np.log10(0.5), abs=1e-9)
    assert oy[np.argmin(np.abs(ox - 23))] == pytest.approx(20 * np.log10(0.05), abs=1e-9)
    labels = {(t.get_position()[0], t.get_text()) for t in ax.texts}
    assert labels == {(20.0, "20"), (40.0, "2x20"), (60.0, "3x20")}
    assert "order" in ax.get_xlabel() and "dB re 1 g" in ax.get_ylabel()
    lo, hi = ax.get_ylim()
    assert hi > oy.max() and lo >= oy.max() - 80.0
    # stems (a line spectrum): one stem per order in range, from the axis' floor to the value
    ax = P.plot_order_spectrum(o, a, [20, 40, 60], (1.0, None), db=True, order_range=(0, 70), stems=True)
    (tops,) = _curves(ax)
    assert tops.get_linestyle() == "None" and tops.get_xdata()[np.argmax(tops.get_ydata())] == pytest.approx(20.0)
    (stems,) = [c for c in ax.collections if isinstance(c, LineCollection)]
    seg = stems.get_segments()
    assert len(seg) == len(tops.get_xdata()) == np.count_nonzero((o > 0) & (o <= 70))
    assert all(sg[0, 1] == pytest.approx(ax.get_ylim()[0]) and sg[0, 0] == sg[1, 0] for sg in seg)


def test_averaged_order_spectrum_keeps_tones_and_smooths_noise():
    """Segments of 4 revolutions (Hann, 50 % overlap) of 64 revolutions: a 0.2 g tone at
    order 16 keeps its amplitude at order 16 (resolution 1/4 order); the noise floor's
    bin-to-bin scatter is far below the single-record spectrum's."""
    rng = np.random.default_rng(1)
    spr, n_rev = 128, 64
    th = np.arange(spr * n_rev) / spr
    x = 0.2 * np.sin(2 * np.pi * 16 * th) + rng.normal(0.0, 0.05, th.size)
    o, a = S.averaged_order_spectrum(x, spr, 4)
    assert o[1] == pytest.approx(0.25)
    assert o[np.argmax(a)] == pytest.approx(16.0) and a.max() == pytest.approx(0.2, rel=0.03)
    o1, a1 = S.order_spectrum(x, spr)
    floor = lambda oo, aa: np.std(20 * np.log10(aa[(oo > 20) & (oo < 60)]))   # noqa: E731
    assert floor(o, a) < 0.5 * floor(o1, a1)
    with pytest.raises(ValueError, match="revs_per_segment"):
        S.averaged_order_spectrum(x[:spr * 3], spr, 4)


def test_psd_level_in_db_per_hz_and_mesh_marks():
    """White noise of variance s^2 at fs: the one-sided PSD is 2 s^2 / fs, the plotted
    median is 10 log10 of that (within 1 dB); the mesh frequency 600 Hz and its harmonics
    are marked in kHz up to the range, the first five labelled."""
    rng = np.random.default_rng(0)
    fs, s = 20_000.0, 0.3
    x = rng.normal(0.0, s, 200_000)
    f, p = S.welch_psd(x, fs, nperseg=2048)
    ax = P.plot_psd(f, p, mesh_hz=600.0, n_harmonics=6)
    (curve,) = _curves(ax)
    assert np.median(curve.get_ydata()) == pytest.approx(10 * np.log10(2 * s**2 / fs), abs=1.0)
    np.testing.assert_allclose(_vlines(ax, P.MESH_COLOR), 0.6 * np.arange(1, 7))
    assert [t.get_text() for t in ax.texts] == ["f_m", "2f_m", "3f_m", "4f_m", "5f_m"]
    assert ax.get_xlim() == pytest.approx((0.0, 6.5 * 0.6))
    assert "kHz" in ax.get_xlabel() and "/Hz" in ax.get_ylabel()


def test_signal_figure_steady_speed():
    """`simulate --plot`'s figure at a steady speed: per channel the signal and its Welch PSD
    with the mesh frequency (order 20 x 30 rps) marked, and the first channel's order
    spectrum, whose curve peaks at the tone's order 20 (shaft orders, not Hz)."""
    fs, speed = 25_000.0, 30.0
    t = 0.3 + np.arange(int(0.4 * fs)) / fs
    x = 0.8 * np.sin(2 * np.pi * 20 * speed * t) + 0.01 * np.sin(2 * np.pi * 3 * speed * t)
    fig = P.plot_signal(t, {"vertical": x, "speed_in": np.full(t.size, speed)}, fs, title="T",
                        mesh_orders=[20], speed_rps=speed, units={"vertical": "g", "speed_in": "rps"})
    assert len(fig.axes) == 4                         # vertical: time + PSD; speed_in: time; order spectrum
    psd = _by_title(fig, "Welch PSD")
    np.testing.assert_allclose(_vlines(psd, P.MESH_COLOR), 0.6 * np.arange(1, 9))
    (c,) = _curves(psd)
    assert c.get_xdata()[np.argmax(c.get_ydata())] == pytest.approx(0.6, abs=25_000 / 4096 / 1e3)
    os_ = _by_title(fig, "order spectrum")
    assert _vlines(os_, P.MESH_COLOR) == [20.0, 40.0, 60.0]
    (c,) = _curves(os_)
    assert c.get_xdata()[np.argmax(c.get_ydata())] == pytest.approx(20.0)
    assert np.max(c.get_ydata()) == pytest.approx(20 * np.log10(0.8), abs=0.05)
    assert [ax.get_ylabel() for ax in fig.axes][:1] == ["vertical (g)"]
    assert any(ax.get_ylabel() == "speed_in (rps)" for ax in fig.axes)


def test_signal_figure_run_up_spectrogram():
    """A run-up (10 -> 20 rps) of a tone at order 20: a spectrogram instead of the PSD,
    whose loudest frequency in each time column follows 20 x speed(t), with the dashed
    order tracks k x 20 x speed(t)."""
    fs = 20_000.0
    t = np.arange(int(1.0 * fs)) / fs
    sp = 10.0 + 10.0 * t
    rev = 10.0 * t + 5.0 * t**2
    x = np.sin(2 * np.pi * 20 * rev)
    fig = P.plot_signal(t, {"vertical": x}, fs, mesh_orders=[20], speed_rps=sp)
    assert len(fig.axes) == 3                         # time, spectrogram, its colorbar (no order spectrum)
    ax = _by_title(fig, "spectrogram")
    (mesh,) = [c for c in ax.collections if isinstance(c, QuadMesh)]
    z = np.asarray(mesh.get_array()).reshape(mesh.get_coordinates().shape[0] - 1, -1) \
        if np.ndim(mesh.get_array()) == 1 else np.asarray(mesh.get_array())
    fk = np.asarray(mesh.get_coordinates())[:, 0, 1]
    tk = np.asarray(mesh.get_coordinates())[0, :, 0]
    fc, tc = 0.5 * (fk[1:] + fk[:-1]), 0.5 * (tk[1:] + tk[:-1])
    peak = fc[np.argmax(z, axis=0)]                   # kHz, per time column
    np.testing.assert_allclose(peak, 20 * (10.0 + 10.0 * tc) / 1e3, atol=2 * fs / 1024 / 1e3)
    tracks = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
    assert len(tracks) >= 4
    for k, ln in enumerate(tracks[:4], start=1):
        tt, ff = (np.asarray(v, float) for v in ln.get_data())
        np.testing.assert_allclose(ff, k * 20 * (10.0 + 10.0 * tt) / 1e3, rtol=1e-12)


def test_rotate_revolution_is_exact():
    """A record starting at wheel angle 0.3 rev re-indexed to start at angle 0."""
    n = 512
    phi = np.arange(n) / n

    def f(a):
        return np.cos(2 * np.pi * 3 * a) + 0.5 * np.sin(2 * np.pi * 17 * a)

    np.testing.assert_allclose(PD.rotate_revolution(f(0.3 + phi), 0.3), f(phi), atol=1e-12)
    np.testing.assert_allclose(PD.rotate_revolution(f(1.3 + phi), 1.3), f(phi), atol=1e-12)


def test_tsa_difference_figure_marks_the_faulted_tooth():
    """Healthy: mesh order 40 only (its difference signal is ~0); faulty: plus a pulse at
    tooth 10 (90 deg). Four panels; the faulted tooth's line at 360 x 10 / 40 = 90 deg on
    each, its passage shaded over the contact ratio; the faulty difference peaks at the
    pulse; both rows on one amplitude scale."""
    n, z = 1024, 40
    ang = np.arange(n) * 360.0 / n
    healthy = np.cos(z * np.deg2rad(ang))
    pulse = 0.6 * np.exp(-0.5 * ((ang - 95.0) / 1.5) ** 2)
    ind = ({"rms": 0.0, "fm4": 3.0, "fm0": 1.0}, {"rms": 0.1, "fm4": 9.0, "fm0": 2.0})
    fig = PD.plot_tsa_difference(healthy, healthy + pulse, z, fault_tooth=10, contact_ratio=2.65, indicators=ind)
    assert len(fig.axes) == 4
    titles = [ax.get_title() for ax in fig.axes]
    assert titles[0].startswith("healthy: TSA") and titles[1].startswith("faulty: TSA")
    assert titles[2].startswith("healthy: difference") and titles[3].startswith("faulty: difference")
    assert "FM4 (kurtosis) 9" in titles[3]
    for ax in fig.axes:
        assert _vlines(ax, PD.FAULT_COLOR) == [90.0]
        (span,) = [p for p in ax.patches if p.get_label() == "its passage through the mesh"]
        x = (span.get_x(), span.get_x() + span.get_width()) if hasattr(span, "get_width") \
            else tuple(np.asarray(span.get_xy())[:, 0][[0, 2]])
        assert (min(x), max(x)) == pytest.approx((90.0, 90.0 + 360.0 * 2.65 / z))
        assert ax.get_xlim() == (0.0, 360.0)
    dh, df = (np.asarray(_curves(fig.axes[i])[0].get_ydata()) for i in (2, 3))
    assert np.max(np.abs(dh)) < 1e-9
    assert ang[np.argmax(df)] == pytest.approx(95.0, abs=360.0 / n)
    assert fig.axes[0].get_ylim() == fig.axes[1].get_ylim()
    assert fig.axes[2].get_ylim() == fig.axes[3].get_ylim()


def test_gms_fault_zoom_and_signal_comparison():
    """The GMS figure: two panels, the cycles where faulty and healthy differ shaded, the
    zoom panel over the given cycles; the signals figure: one row per signal on one scale
    and the overlaid PSDs, the marks at the given times on the faulty row only."""
    tau = np.arange(40 * 64) / 64
    kh = 3e8 + 2e7 * (np.mod(tau, 1.0) < 0.6)
    kf = kh.copy()
    kf[(tau > 10.2) & (tau < 11.5)] *= 0.7
    fig = PG.plot_gms_fault_zoom(tau, kf, kh, (8.5, 14.0))
    assert len(fig.axes) == 2
    assert fig.axes[1].get_xlim() == (8.5, 14.0)
    assert fig.axes[0].get_xlim() == (0.0, tau[-1])
    (shade,) = [c for c in fig.axes[0].collections if isinstance(c, PolyCollection)]
    xs = np.concatenate([p.vertices[:, 0] for p in shade.get_paths()])
    assert xs.min() == pytest.approx(10.2, abs=1 / 64) and xs.max() == pytest.approx(11.5, abs=1 / 64)
    fs = 10_000.0
    t = np.arange(4000) / fs
    h, f = np.sin(2 * np.pi * 500 * t), 2 * np.sin(2 * np.pi * 500 * t)
    fig = P.plot_signal_comparison(t, {"healthy": h, "faulty": f}, fs, mesh_hz=500.0,
                                   marks={"faulty": [0.1, 0.2]}, mark_label="tooth 10 engages")
    assert len(fig.axes) == 3
    assert fig.axes[0].get_ylim() == fig.axes[1].get_ylim()
    assert _vlines(fig.axes[0]) == [] and _vlines(fig.axes[1]) == [0.1, 0.2]
    np.testing.assert_allclose(_vlines(fig.axes[2], P.MESH_COLOR), 0.5 * np.arange(1, 11))
    assert [ln.get_label() for ln in _curves(fig.axes[2])] == ["healthy", "faulty"]
