"""Issue 17: the simulated PHM09 spectrum has its mesh lines at the gearbox's mesh orders.

PHM09 helical gearbox (gearjax/data/phm09.py): 16:48 then 24:40, so the intermediate shaft
turns at 1/3 and the output at 0.2 of the input speed; stage-1 mesh 16 f_in = 80 output
orders, stage-2 mesh 24/3 = 8 f_in = 40 output orders. With ideal gears the response is
periodic with the stage-2 mesh period (1/8 input revolution), so all its lines sit at
multiples of 40 output orders.

The notebook 05 spectrum showed lines at multiples of 26.67 output orders (160 Hz at
30 rps): aliases of the mesh harmonics 480 k Hz folded by the 20 kHz sampling of the
instantaneous simulated acceleration (gcd(480, 20000) = 160 Hz), not a ratio error. The
pipeline here is the notebook's: simulate at 8 x 20 kHz, decimate (anti-aliased) to
20 kHz, drop the filter's edges, resample to the input angle, order spectrum in output
orders. Sampled plainly at 20 kHz, 23 % of the input channel's power (1-250 output orders)
sits on the 40-order grid (output channel 94 %); anti-aliased 99.8 % (99.96 %)
(docs/calibration.md, "PHM09 spectrum: orders").
"""
import jax.numpy as jnp
import numpy as np
import pytest

from gearjax import signals as S
from gearjax.dynamics.assembly import assemble
from gearjax.dynamics.simulate import Simulator
from gearjax.presets import get_train

SPEED = 30.0        # rps, the PHM09 records' lowest nominal speed
FS = 20_000.0       # analysis rate [Hz] (notebook 05, fast mode)
Q = 8               # oversampling factor of the simulation
TRIM = 40           # decimated samples dropped at each end (filter edges, signals.decimate)
RATIO = 5.0         # input / output speed (48/16 x 40/24)
SPR = 256


def _grid_fraction(o, a, step, lo=1.0, hi=250.0, width=0.5):
    m = (o > lo) & (o < hi)
    near = np.abs(o - step * np.round(o / step)) < width
    return float(np.sum(a[m & near] ** 2) / np.sum(a[m] ** 2))


def test_train_ratios_and_mesh_orders():
    s = assemble(get_train("phm09_helical"))
    ratio = dict(zip(s.dof_names, np.asarray(s.speed_ratio)))
    assert ratio["theta_input_pinion"] == 1.0
    assert ratio["theta_intermediate_gear"] == pytest.approx(-16 / 48, rel=1e-12)
    assert ratio["theta_intermediate_pinion"] == pytest.approx(-16 / 48, rel=1e-12)
    assert ratio["theta_output_gear"] == pytest.approx(0.2, rel=1e-12)
    assert ratio["theta_brake"] == pytest.approx(0.2, rel=1e-12)
    # mesh phase over one input revolution (nominal rotation, and the state of a rigid rotation)
    ang = 2 * np.pi * np.arange(1024) / 1024
    x_rigid = jnp.asarray(np.asarray(s.speed_ratio)[None, :] * ang[:, None])
    for m, order in zip(s.meshes, (16.0, 8.0)):
        assert float(m.nominal_phase(jnp.asarray(2 * np.pi))) == pytest.approx(order, rel=1e-12)
        tau = np.asarray(m.nominal_phase(jnp.asarray(ang)))
        np.testing.assert_allclose(np.asarray(m.phase(x_rigid)), tau, rtol=0, atol=1e-12)
        # the stiffness along the rotation: every AC line at a multiple of the mesh order
        k = np.asarray(m.stiffness(jnp.asarray(tau)))
        P = np.abs(np.fft.rfft(k - k.mean())) ** 2
        step = int(order)
        assert P[step::step].sum() / P.sum() == pytest.approx(1.0, abs=1e-9)
        assert int(np.argmax(P)) == step               # fundamental strongest (measured: 9.3e6 / 9.9e6 N/m)
    # stage 2's stiffness has its power at odd multiples of 8 input orders (not a 16-order line)
    k1 = np.asarray(s.meshes[1].stiffness(s.meshes[1].nominal_phase(jnp.asarray(ang))))
    P1 = np.abs(np.fft.rfft(k1 - k1.mean())) ** 2
    assert P1[8::16].sum() / P1.sum() > 0.9            # measured 0.994


@pytest.fixture(scope="module")
def ideal_spectra():
    sim = Simulator(get_train("phm09_helical"), fs_hz=Q * FS, duration_s=0.2 + (2 * TRIM + 2) / FS, settle_s=0.1,
                    channels=("input", "output", "speed_in"))
    r = sim.simulate(SPEED, 3.5)
    speed = S.decimate(r.channels["speed_in"][0], Q)[TRIM:-TRIM]
    out = {}
    for ch in ("input", "output"):
        x = S.decimate(r.channels[ch][0], Q)[TRIM:-TRIM]
        ra = S.angular_resample(x, FS, speed_rps=speed, samples_per_rev=SPR)
        assert ra.n_rev == 6
        out[ch] = S.order_spectrum(ra.x, SPR, normalise_to="output", ratio=RATIO)
    return out


@pytest.mark.parametrize("channel", ["input", "output"])
def test_ideal_spectrum_lines_at_mesh_orders(ideal_spectra, channel):
    o, a = ideal_spectra[channel]
    assert o[1] == pytest.approx(RATIO / 6, rel=1e-12)         # 6 input revolutions
    # measured: 0.9982 (input), 0.9996 (output); sampled at 20 kHz without oversampling
    # 0.23 (input) and 0.94 (output): the aliases sit at multiples of 26.67 output orders
    assert _grid_fraction(o, a, 40.0) > 0.99
    assert _grid_fraction(o, a, 80.0 / 3.0) < 0.9               # the alias grid is not where the power is
    band = o < 175
    peak = o[band][np.argmax(a[band])]
    assert abs(peak - 40 * round(peak / 40)) < 0.5
    assert peak > 1
    # stage 2 (40 output orders) shows at an odd multiple of 40, which stage 1 (80 k) cannot make
    odd = max(a[np.argmin(np.abs(o - k))] for k in (40.0, 120.0, 200.0))
    assert odd > 0.1 * a[(o > 1) & (o < 250)].max()


def test_decimate_passes_the_band_and_stops_aliases():
    fs = Q * FS
    t = np.arange(32000) / fs
    for f, expect, tol in ((1000.0, 1.0, 5e-3), (8000.0, 1.0, 5e-3)):      # measured 1.0013, 1.0020
        y = S.decimate(np.sin(2 * np.pi * f * t), Q)[TRIM:-TRIM]
        assert np.std(y) * np.sqrt(2) == pytest.approx(expect, abs=tol)
    # 15 kHz would alias to 5 kHz at full amplitude with every 8th sample; measured 3.4e-4
    y = S.decimate(np.sin(2 * np.pi * 15000.0 * t), Q)[TRIM:-TRIM]
    assert np.std(y) * np.sqrt(2) < 1e-3
    assert np.std(np.sin(2 * np.pi * 15000.0 * t)[::Q]) * np.sqrt(2) == pytest.approx(1.0, abs=1e-3)
    with pytest.raises(ValueError, match="integer"):
        S.decimate(np.ones(100), 2.0)
    with pytest.raises(ValueError, match="fewer than"):
        S.decimate(np.ones(3), 2)
