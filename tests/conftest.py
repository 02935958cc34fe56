"""Shared test fixtures.

The group's-model reference files are copied into tests/data/bgu-spur (README there), so
every comparison runs on a fresh clone. Only the PHM09 measured data stays in ../shared:
its tests skip when it is absent, except under CI (CI=true), where that is a failure.
"""
import os
from pathlib import Path

# The XLA CPU compiler of the test processes (and of the kernels, CLI subprocesses and dask
# workers they start, which inherit the environment), set before JAX starts its backend:
# XLA's legacy elemental emitters instead of its fusion emitters. The suite's cost is mostly
# compiling (test_dynamics + test_faults: 483 s of 592 s), and these compile a third cheaper
# (test_dynamics' gradient program: 21.0 -> 13.6 s of backend compile, 18.1 -> 14.5 s wall).
# The operations are the same, so results agree to round-off (an RMS to 3e-11 relative;
# test_faults' extent_mm severity gradient to its 6 digits). Not used, measured wrong: LLVM optimisation
# level 0 (--xla_backend_optimization_level=0, which JAX_DISABLE_MOST_OPTIMIZATIONS sets)
# compiled 1.5x cheaper still but gave a reverse-mode gradient 11.6 % off (test_faults'
# extent_mm severity: AD -8.207 against FD -9.284, the default's AD -9.2836).
# LLVM at optimisation level 1 with its expensive passes off: -12 % of the CPU of test_faults'
# severity gradients + test_stiffness' convergence (paired runs: 123 -> 108.5 CPU-s; level 1
# alone -8 %, the passes alone -2 %), every gradient of those still AD = FD at its bound; the
# full suite's AD = FD checks are the check that these flags compile the same arithmetic.
# The HLO passes, not LLVM, are most of what is left (the modal solver's reverse-mode program:
# 73 of 119 s in HLO passes, 90 s even at level 0); disabling the while-loop passes gained
# nothing more in paired runs (-11 % with them off, as these flags alone).
# GEARJAX_TEST_XLA_FAST=0 keeps XLA's defaults (as the wheel check, scripts/check_wheel.sh,
# and every user run do); a flag already in XLA_FLAGS wins.
_FAST_XLA = ("--xla_cpu_use_fusion_emitters=false", "--xla_backend_optimization_level=1",
             "--xla_llvm_disable_expensive_passes=true")
if os.environ.get("GEARJAX_TEST_XLA_FAST", "1") != "0":
    _have = os.environ.get("XLA_FLAGS", "")
    os.environ["XLA_FLAGS"] = " ".join([_have] + [f for f in _FAST_XLA if f.split("=")[0] not in _have]).strip()

# Equinox's runtime checks as NaN-returning conds, not host callbacks (set before equinox is
# imported; children inherit it). JAX never writes a program holding a host callback to its
# persistent compilation cache, so with the default ("raise") the solvers' programs
# (`Simulator`'s `_run_jit`, the `ModalSolver`'s, the gradient programs) were compiled afresh
# by every test process, notebook kernel, CLI child and Dask worker. Nothing is lost: gearjax
# checks every input on the host, in constructors, before `jit` (tests/test_bad_input.py);
# its one runtime check inside a program (the ModalSolver's speed bound) and diffrax's own
# (max_steps) would turn the result into NaNs, which every numerical assertion of the suite
# fails on; tests/test_runtime_checks.py runs that check with the default in a child process.
os.environ.setdefault("EQX_ON_ERROR", "nan")

import pytest  # noqa: E402

import gearjax  # noqa: E402,F401  (enables float64)

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "tests" / "data" / "bgu-spur"
SHARED = ROOT.parent / "shared"
PHM09 = SHARED / "data" / "phm09-helical1"


def _persistent_compilation_cache() -> None:
    """One persistent compilation cache for the test processes and every process they start
    (CLI children, notebook kernels, Dask workers: the settings go into os.environ, which they
    inherit): a program compiled by one pytest-xdist worker or child is read back by the
    others. Every program is written (minimum compile time 0, whatever the cache directory).
    Keyed by the program, the compile options and the jax/jaxlib versions, so a stale entry is
    never used. JAX_COMPILATION_CACHE_DIR puts it elsewhere; GEARJAX_TEST_JAX_CACHE=0 compiles
    everything afresh (no persistent cache)."""
    import jax

    if os.environ.get("GEARJAX_TEST_JAX_CACHE", "1") == "0":
        return
    cache = os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(ROOT / ".pytest_cache" / "jax-compilation"))
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    os.environ["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "0"
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


_persistent_compilation_cache()


# Modules that build the same compiled programs run in one group (one worker), so the second
# reuses the first's in-process programs instead of tracing and lowering them again:
# test_calibrate_path's synthetic problem is test_calibrate's (tests/calib_problem.py);
# test_store_integrity's and test_stream's stores are test_datasets' reference store's spec
# (tests/tiny_spec.py).
SHARED_GROUPS = {"test_calibrate_path": "test_calibrate", "test_store_integrity": "test_datasets",
                 "test_stream": "test_datasets"}


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """For `--dist loadgroup` (make test): a test module is one group (one worker builds its
    module fixtures once), modules sharing programs one group (SHARED_GROUPS), the notebooks
    one group each (each runs in a kernel of its own; in one group they were the suite's
    last straggler). Runs before xdist's own hook, which reads the groups."""
    for item in items:
        mod = item.module.__name__ if item.module is not None else item.nodeid
        group = f"{mod}::{item.name}" if mod.endswith("test_notebooks") else SHARED_GROUPS.get(mod, mod)
        item.add_marker(pytest.mark.xdist_group(group))


def pytest_addoption(parser):
    parser.addoption("--timing-report", metavar="FILE", default=None,
                     help="per-test wall, CPU and JAX compile time, written to FILE (JSON) and summarised "
                          "(tests/timing_plugin.py; `make test-profile`)")


def pytest_configure(config):
    config.addinivalue_line("markers", "end_to_end: the longest end-to-end items (the notebooks run in kernels, "
                            "the kill/resume of dataset runs across processes): `make test-all` runs them, "
                            "`make test` deselects them (-m 'not end_to_end')")
    path = config.getoption("timing_report")
    if path:
        from timing_plugin import TimingPlugin

        config.pluginmanager.register(TimingPlugin(config, Path(path).resolve()), "gearjax-timing")


def _rss_mb() -> float:
    """This process's resident memory (MB; Linux /proc, else 0)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return 0.0


def _malloc_trim() -> None:
    """Give glibc's freed heap back to the system (no-op elsewhere)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


# A worker's memory between test modules. Freed memory stays in glibc's heap (a worker's RSS
# only grows): `malloc_trim` at each module's end returns it and keeps every compiled program
# (a probe: three spur Simulators 614 -> 460 MB, the program reused in 0.01 s). Past
# GEARJAX_TEST_MAX_RSS_MB (default 5000) the worker also drops its compiled programs
# (`jax.clear_caches`): three workers at 5-7 GB each and a notebook kernel are this machine's
# 23 GB (the OOM killer took a worker at 93-97 % of `make test-all` while leaked kernels held
# 6.8 GB more; studies/reproduce_paper.py now shuts them down).
_MAX_RSS_MB = float(os.environ.get("GEARJAX_TEST_MAX_RSS_MB", "5000"))


def pytest_runtest_teardown(item, nextitem):
    if nextitem is not None and nextitem.module is item.module:
        return
    _malloc_trim()
    if _rss_mb() > _MAX_RSS_MB:
        import gc

        import jax

        jax.clear_caches()
        gc.collect()
        _malloc_trim()


def pytest_sessionstart(session):
    if os.environ.get("CI", "").lower() == "true" and not PHM09.is_dir():
        raise pytest.UsageError(f"CI=true but the PHM09 data {PHM09} is absent (../shared is required in CI)")


@pytest.fixture
def ref_dir():
    return REF


@pytest.fixture
def phm09_dir():
    if not PHM09.is_dir():
        pytest.skip("../shared/data/phm09-helical1 is absent")
    return PHM09
