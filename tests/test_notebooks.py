"""Execute every tutorial notebook (notebooks/NN_*.py, jupytext percent format) top to
bottom in fast mode (GEARJAX_FAST=1), as CI does.

The notebooks are converted to ipynb in memory and run by nbclient in a kernel started
as `sys.executable -m ipykernel_launcher` (this interpreter, i.e. the venv's; no
kernelspec is installed or looked up). Each notebook asserts its own checks inline (a
failing assert fails the cell, hence the test); here we also check a few printed
numbers. A JAX persistent compilation cache shared by the kernels of this session
saves some recompilation.
"""
from __future__ import annotations

import importlib.util
import os
import re
import sys
from pathlib import Path

import pytest

# End to end (each notebook in a kernel of its own, compiling its own programs): in
# `make test-all` (and .ci/run), not in `make test` (tests/conftest.py, README).
pytestmark = pytest.mark.end_to_end

pytest.importorskip("jupytext")
pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("reproduce_paper", ROOT / "studies" / "reproduce_paper.py")
rp = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rp)

NOTEBOOKS = rp.notebook_paths()


@pytest.fixture(scope="session")
def jax_cache(tmp_path_factory):
    """The kernels' persistent compilation cache: the test processes' one when they have
    one (conftest; shared by every pytest-xdist worker, so a notebook reads back what
    another notebook or a test module compiled), else one for this session."""
    import jax

    return jax.config.jax_compilation_cache_dir or tmp_path_factory.mktemp("jax_cache")


def _numbers(pattern, text):
    return [float(m) for m in re.findall(pattern, text)]


def test_kernel_is_this_interpreter(tmp_path):
    import nbformat

    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("import os, sys; print(sys.executable); print(os.environ['GEARJAX_FAST']); "
                                          "print(os.getpid())")]
    p = tmp_path / "k.ipynb"
    nbformat.write(nb, p)
    import jupytext

    out, _ = rp.execute_notebook(p, fast=True, timeout=120)
    text = rp.notebook_text(out).split()
    assert Path(text[0]).resolve() == Path(sys.executable).resolve()
    assert text[1] == "1"
    # the kernel is shut down and reaped when the notebook ends (leaked kernels once filled memory)
    with pytest.raises(ProcessLookupError):
        os.kill(int(text[2]), 0)
    del jupytext


def test_notebooks_found():
    names = [p.name for p in NOTEBOOKS]
    for n in ("01_mesh_stiffness.py", "02_profile_errors.py", "03_vibration.py", "04_operating_conditions.py",
              "05_spectrum.py"):
        assert n in names


CHECKS = {
    "01": lambda t: (_numbers(r"eps_gamma = ([\d.]+)", t)[0] == pytest.approx(2.65, abs=0.02)
                     and 5 < _numbers(r"= ([\d.]+) N/\(mm um\) per face width", t)[0] < 40),
    "02": lambda t: "f_Ha_um=11.0, f_f_um=13.0" in t,
    "03": lambda t: len(_numbers(r"RMS ideal ([\d.]+) g", t)) == 3,
    "04": lambda t: "STUDY TIME" in t and "largest DIN7 jump" in t,
    "05": lambda t: "khk:" in t and "phm09 simulated" in t,
    "06": lambda t: "geometry scan: 2 points" in t and "load ratios: max |rel error|" in t,
    "09": lambda t: "fault / no fault right on" in t and "held-out accuracy" in t,
}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, jax_cache, tmp_path):
    need = {"06": "gearjax.calibrate", "07": "gearjax.datasets"}.get(path.name[:2])
    if need and importlib.util.find_spec(need) is None:
        pytest.skip(f"{need} is not available")
    nb, seconds = rp.execute_notebook(path, fast=True, fig_dir=tmp_path / "figs", cache_dir=jax_cache, timeout=900)
    text = rp.notebook_text(nb)
    print(f"{path.name}: {seconds:.1f} s")
    assert "notebook time" in text, "the notebook did not reach its last cell"
    check = CHECKS.get(path.name[:2])
    if check is not None:
        assert check(text), f"{path.name}: printed numbers out of range:\n{text[-3000:]}"
    assert any((tmp_path / "figs").glob("*.png")), "the notebook saved no figure"
