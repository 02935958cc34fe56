"""The runtime checks inside compiled programs, with equinox's checks on.

The suite runs with EQX_ON_ERROR=nan (tests/conftest.py: programs without host callbacks
are written to the persistent compilation cache). Here a child process runs with equinox's
default (raise) and calls the ModalSolver's pure `__call__` under `jit` above its
`max_speed_rps` (the host-side `run_batch` refuses that before any work, so only a traced
caller reaches the in-program check): the call must raise, naming the bound. The same
child calls the Simulator's pure `__call__` under `jit` with a NaN speed (concrete
values are refused on the host, tests/test_bad_input.py; a traced one by `eqx.error_if`):
it must raise, naming speed_rps. (Under EQX_ON_ERROR=nan equinox documents that the same
calls return NaNs instead, which every numerical assertion of the suite fails on.)
"""
import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHILD = textwrap.dedent("""
    import sys
    import jax, jax.numpy as jnp, numpy as np
    from gearjax import Simulator, get_train, ModalSolver
    sim = Simulator(get_train("bgu_spur_17_38"), fs_hz=20_000.0, duration_s=0.002, settle_s=0.0,
                    channels=("dte_0",))
    traced = jax.jit(lambda s, l: sim(s, l))
    try:
        y = np.asarray(traced(jnp.asarray(np.nan), jnp.asarray(10.0)))
        print("SIM RETURNED", bool(np.all(np.isnan(y))))
    except Exception as e:                      # equinox's runtime error (raise mode)
        print("SIM RAISED", "speed_rps is not finite" in str(e))
    solver = ModalSolver(sim, max_speed_rps=30.0)
    run = jax.jit(lambda s, l: solver(s, l))
    ok = np.asarray(run(jnp.array([20.0]), jnp.array([10.0])))
    assert np.all(np.isfinite(ok)) and np.std(ok) > 0, ok
    try:
        y = np.asarray(run(jnp.array([40.0]), jnp.array([10.0])))
        print("MODAL RETURNED", bool(np.all(np.isnan(y))))
    except Exception as e:
        print("MODAL RAISED", "max_speed_rps" in str(e))
""")


def _run(on_error):
    env = dict(os.environ, EQX_ON_ERROR=on_error, PYTHONPATH=str(ROOT))
    p = subprocess.run([sys.executable, "-c", _CHILD], env=env, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return dict(line.split(" ", 1) for line in p.stdout.strip().splitlines())


def test_traced_checks_raise_with_equinox_checks_on():
    out = _run("raise")
    assert out.get("SIM") == "RAISED True", out            # Simulator.__call__: a traced NaN speed
    assert out.get("MODAL") == "RAISED True", out          # ModalSolver.__call__: above max_speed_rps

