"""Anti-aliased output (`Simulator(oversample=q)`, `gearjax.dynamics.antialias`): the
filter's response, the plumbing (exactly the fine-grid simulation filtered), the physics
(the folded lines gone from a periodic response's spectrum), the modal solver and the
datasets path, and bad input."""
import json

import numpy as np
import pytest
from scipy.signal import freqz

from gearjax.dynamics.antialias import HALF_PERIODS, fir_taps
from gearjax.dynamics.modal import ModalSolver
from gearjax.dynamics.simulate import Simulator
from gearjax.presets import get_train

FS = 20_000.0
SPEED, LOAD = 40.0, 10.0
Z_PINION = 17                                     # bgu_spur_17_38: mesh at 17 x 40 = 680 Hz


@pytest.mark.parametrize("q", [2, 4])
def test_filter_passband_and_stopband(q):
    """0-0.4 fs within 2e-4 of unity (achieved 1.06e-4), at most -78.5 dB from 0.5 fs on
    (achieved -79.0 dB at q = 2, -79.2 at q = 4: Kaiser's 80 dB design with his length
    formula's 2 x 25 q + 1 taps, which it approximates to 1 dB)."""
    w, H = freqz(fir_taps(q), worN=40_000, fs=q * FS)
    assert np.max(np.abs(np.abs(H[w <= 0.4 * FS]) - 1.0)) < 2e-4
    assert 20 * np.log10(np.max(np.abs(H[w >= 0.5 * FS]))) < -78.5
    assert fir_taps(q).size == 2 * HALF_PERIODS * q + 1


@pytest.fixture(scope="module")
def spur():
    return get_train("bgu_spur_17_38")


@pytest.fixture(scope="module")
def oversampled(spur):
    # 0.05 s = 34 mesh periods: every mesh harmonic on a DFT bin (20 Hz)
    sim = Simulator(spur, fs_hz=FS, duration_s=0.05, settle_s=0.3, channels=("vertical", "speed_in"), oversample=8)
    return sim, np.asarray(sim.run(SPEED, LOAD))


def test_equals_the_fine_grid_simulation_filtered(spur, oversampled):
    """The oversampled run is the simulation at 8 fs (same steps) low-passed by the FIR
    and taken every 8th sample (to 1e-9 of the peak), its state channels the fine
    simulation at the output instants; the output grid is fs's."""
    sim, y = oversampled
    fine = Simulator(spur, fs_hz=8 * FS, duration_s=sim.n_out_fine / (8 * FS), settle_s=sim.n_lead_fine / (8 * FS),
                     channels=("vertical", "speed_in"))
    assert fine.h == pytest.approx(sim.h, rel=1e-12)
    yf = np.asarray(fine.run(SPEED, LOAD))
    h = fir_taps(8)
    filt = np.convolve(yf[0], h[::-1], mode="valid")[::8]
    assert filt.size == sim.n_out == y.shape[1]
    assert np.max(np.abs(filt - y[0])) < 1e-9 * np.max(np.abs(y[0]))
    np.testing.assert_allclose(y[1], yf[1, HALF_PERIODS * 8::8][:sim.n_out], rtol=1e-12)
    np.testing.assert_allclose(sim.times(), fine.times()[HALF_PERIODS * 8::8][:sim.n_out], rtol=1e-12)


def _grid_fraction(y):
    """Share of the AC power on the mesh harmonics' DFT bins (34 mesh periods per record)."""
    p = np.abs(np.fft.rfft(y - y.mean())) ** 2
    k = np.arange(p.size)
    return float(np.sum(p[(k % 34 == 0) & (k > 0)]) / np.sum(p[1:]))


def test_folded_lines_removed(spur, oversampled):
    """Ideal spur gears at constant speed respond periodically at the mesh period, so
    their spectrum lives on the mesh harmonics; sampled plainly at 20 kHz the harmonics
    above 10 kHz fold onto the 40 Hz grid between them (the spur's GMS jumps drive
    harmonics up to its 69.6 kHz mode and beyond). Oversampled by 8 (fine grid 160 kHz):
    > 99.8 % of the power on the harmonics (achieved 99.88 %; what remains folds at the
    fine grid: 99.61 % with q = 4, 99.9992 % with q = 16); plain: under 90 % (achieved 55 %)."""
    sim, y = oversampled
    plain = Simulator(spur, fs_hz=FS, duration_s=0.05, settle_s=0.3, channels=("vertical",))
    yp = np.asarray(plain.run(SPEED, LOAD))[0]
    fa, fp = _grid_fraction(y[0]), _grid_fraction(yp)
    print(f"power on the mesh harmonics: oversampled {fa:.5f}, plain {fp:.5f}")
    assert fa > 0.998
    assert fp < 0.9


def test_modal_solver_agrees(spur):
    """The modal solver on the oversampled grid (khk, DIN-free, state phase) against the
    Simulator's ETDRK4 with the same oversampling: RMS within 0.5 % (its stated accuracy)."""
    sim = Simulator(get_train("khk"), fs_hz=FS, duration_s=0.03, settle_s=0.02, channels=("vertical", "axial"),
                    oversample=2)
    y = np.asarray(sim.run(SPEED, LOAD))
    ym = np.asarray(ModalSolver(sim).run_batch([SPEED], [LOAD]))[0]
    assert ym.shape == y.shape
    np.testing.assert_allclose(np.std(ym, -1), np.std(y, -1), rtol=5e-3)


@pytest.mark.parametrize("kw,field", [
    (dict(oversample=0), "oversample"),
    (dict(oversample=65), "oversample"),
    (dict(oversample=2.5), "oversample"),
    (dict(oversample=4, settle_s=0.001), "settle_s"),
])
def test_bad_oversample(spur, kw, field):
    with pytest.raises(ValueError, match=field):
        Simulator(spur, fs_hz=FS, duration_s=0.01, **{"settle_s": 0.01, **kw})


def test_dataset_and_cli_oversample(tmp_path, capsys):
    """A spec's `oversample` reaches the stored signals (equal to the Simulator's within
    float32 storage), is omitted from old specs' dicts, refuses a short settle naming
    settle_s; `gearjax simulate --oversample` too."""
    from gearjax.cli.app import main
    from gearjax.datasets import generate, open_dataset
    from gearjax.datasets.spec import DatasetSpec

    base = dict(presets=["bgu_spur_17_38"], speeds_rps=[SPEED], loads_nm=[LOAD], grades=[0], draws=1,
                duration_s=0.01, fs_hz=FS, settle_s=0.02, channels=["vertical"], method="etdrk4")
    assert "oversample" not in DatasetSpec(**base).to_dict()
    spec = DatasetSpec(**base, oversample=2)
    assert DatasetSpec.from_dict(spec.to_dict()) == spec
    generate(spec, tmp_path / "a.zarr")
    got = open_dataset(tmp_path / "a.zarr")["signals"].values[0, 0]
    ref = np.asarray(Simulator(get_train("bgu_spur_17_38"), fs_hz=FS, duration_s=0.01, settle_s=0.02,
                               channels=("vertical",), oversample=2).run(SPEED, LOAD))[0]
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-6 * np.max(np.abs(ref)))
    with pytest.raises(ValueError, match="settle_s"):
        DatasetSpec(**{**base, "settle_s": 0.0005}, oversample=2)
    assert main(["simulate", "--preset", "bgu_spur_17_38", "--duration-s", "0.01", "--settle-s", "0.02",
                 "--fs", "20000", "--oversample", "2", "--grade", "0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["fs_hz"] == FS
    assert main(["simulate", "--preset", "bgu_spur_17_38", "--oversample", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "oversample" in err[0]
