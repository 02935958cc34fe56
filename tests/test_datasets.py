"""Datasets: spec validation, store layout, reproducibility, integrity, crash and resume."""
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import dask
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearjax.datasets as D
from gearjax.cli.app import main
from gearjax.datasets import store as S
from tiny_spec import CHUNK, TINY

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "scripts" / "specs" / "small.toml"


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("ds")


@pytest.fixture(scope="module")
def spec_path(work):
    p = work / "tiny.toml"
    p.write_text(TINY)
    return p


@pytest.fixture(scope="module")
def ref(work, spec_path):
    """The reference store (in-process, chunks of 16) and its summary."""
    out = work / "ref.zarr"
    summary = D.generate(D.load_spec(spec_path), out, chunk_size=CHUNK)
    return out, summary


@pytest.fixture(scope="module")
def c4(ref, work, spec_path):
    """The same spec in chunks of 4 (8 chunks), in-process."""
    out = work / "c4.zarr"
    return out, D.generate(D.load_spec(spec_path), out, chunk_size=4)


@pytest.fixture(scope="module")
def jax_cache(work):
    """Environment for child processes: a shared persistent compilation cache. When this
    process has one (conftest), the children share it: they then read back the programs the
    in-process reference store compiled instead of compiling them again (the same spec, the
    same solver: the same programs)."""
    cache = jax.config.jax_compilation_cache_dir or str(work / "jaxcache")
    return dict(os.environ, JAX_COMPILATION_CACHE_DIR=cache,
                JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0", JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0",
                PYTHONPATH=str(ROOT))


def _arrays(path):
    ds = D.open_dataset(path)
    return ds["signals"].values, ds["valid"].values


def _same(a, b):
    """Bitwise equality of two float32 arrays, NaN included."""
    return np.array_equal(a.view(np.uint32), b.view(np.uint32))


def _assert_same_store(path, ref_path):
    a, va = _arrays(ref_path)
    b, vb = _arrays(path)
    assert _same(a, b) and np.array_equal(va, vb)


def _leftovers(store):
    """What a finished run must not leave: creation folders, temporaries, the lock."""
    store = Path(store)
    found = [p.name for p in store.parent.glob(f".{store.name}.creating-*")]
    found += [str(p) for p in store.rglob("*.partial")]
    found += [str(p) for p in (store / ".gearjax").rglob(".*.tmp-*")]
    return found + ([str(store / ".gearjax" / "lock.json")] if (store / ".gearjax" / "lock.json").exists() else [])


def _dead_pid():
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


# ---------------------------------------------------------------- spec
def test_small_spec_valid():
    s = D.load_spec(SMALL)
    assert s.n_samples == 2 * 2 * 2 * 8 and s.n_time == 4000
    assert s.fs_hz >= 6 * 17 * max(s.speeds_rps)
    assert D.DatasetSpec.from_toml(s.to_toml()) == s


@pytest.mark.parametrize("text, key", [
    ("presets = [", "malformed"),
    (TINY + "\nbogus = 1\n", "bogus: unknown key"),
    (TINY.replace("draws = 4", "draw = 4"), "draw: unknown key (did you mean 'draws'?)"),
    (TINY.replace("[advanced]", "[advanced]\nwidth = 3"), "advanced.width: unknown key"),
    (TINY.replace('speeds_rps = [10.0, 15.0]', 'speeds_rps = []'), "speeds_rps"),
    (TINY.replace("draws = 4", "draws = -2"), "draws = -2 is outside its valid range [1, "),
    (TINY.replace("draws = 4", 'draws = "many"'), "draws must be a number"),
    (TINY.replace("draws = 4", "draws = 1e9"), "draws = 1000000000 is outside its valid range [1, 536870912]"),
    (TINY.replace("loads_nm = [2.0, 5.0]", "loads_nm = [2.0, -5.0]"), "loads_nm[1] = -5.0 is outside"),
    (TINY.replace("grades = [5, 8]", "grades = [5, 13]"), "grades[1]"),
    (TINY.replace("fs_hz = 16000.0", "fs_hz = 1000.0"), "fs_hz = 1000 is outside its valid range [1530, inf)"),
    (TINY.replace("seed = 3", "seed = 4294967296"), "seed = 4294967296 is outside"),
    (TINY.replace('"horizontal"]', '"sideways"]'), "unknown channel 'sideways'"),
    (TINY.replace('force_invalid_samples = [5, 20]', 'force_invalid_samples = [99]'),
     "advanced.force_invalid_samples[0] = 99 is outside its valid range [0, 31]"),
    (TINY.replace("seed = 3", 'seed = 3\nmethod = "rk45"'), "method = 'rk45' is not one of"),
    (TINY.replace("seed = 3", 'seed = 3\nsolver = "rk45"'), "method = 'rk45' is not one of"),   # the earlier name
    (TINY.replace("seed = 3", 'seed = 3\nsolver = "modal"\nmethod = "modal"'), "solver: the earlier name of 'method'"),
    (TINY.replace("seed = 3", 'seed = 3\nprecision = "float16"'), "precision = 'float16' is not one of"),
    (TINY.replace("seed = 3", 'seed = 3\nmethod = "etdrk4"\nprecision = "float32"'),
     "precision = 'float32' is not supported by method 'etdrk4'"),
])
def test_bad_spec(text, key):
    with pytest.raises(ValueError) as e:
        D.DatasetSpec.from_toml(text)
    assert key in str(e.value)


# ---------------------------------------------------------------- store
def test_store_layout_and_labels(ref, spec_path):
    out, summary = ref
    spec = D.load_spec(spec_path)
    assert summary["complete"] and summary["samples"] == spec.n_samples == 32
    ds = D.open_dataset(out)
    assert ds["signals"].dtype == np.float32 and ds["signals"].shape == (32, 2, 800)
    assert ds["signals"].encoding["chunks"] == (16, 2, 800)
    assert list(ds["channel"].values) == ["vertical", "horizontal"]
    assert ds.attrs["gearjax_status"] == "complete" and ds.attrs["gearjax_version"]
    assert D.DatasetSpec.from_dict(json.loads(ds.attrs["spec_json"])) == spec
    assert ds["time"].attrs["units"] == "s" and ds["signals"].attrs["units"] == "g"
    lab = spec.labels()
    for k in ("grade", "speed_rps", "load_nm", "draw", "sample"):
        np.testing.assert_array_equal(ds[k].values, lab[k])
    assert set(ds["preset"].values.tolist()) == {"bgu_spur_17_38"}
    assert np.all(ds["seed"].values == 3)
    # draw fastest, then load, speed, grade
    assert list(ds["draw"].values[:5]) == [0, 1, 2, 3, 0] and ds["load_nm"].values[4] == 5.0
    assert ds["grade"].values[15] == 5 and ds["grade"].values[16] == 8
    # markers: checksums of exactly the stored chunk, and its file sizes
    import hashlib

    rec = S.markers(out)[1]
    sig = ds["signals"].values[16:32]
    assert rec["signals_sha256"] == hashlib.sha256(sig.tobytes()).hexdigest()
    assert rec["shape"] == [16, 2, 800] and rec["invalid"] == [20]
    files = S.chunk_files(out, 1)
    assert rec["file_bytes"] == {k: p.stat().st_size for k, p in files.items()}
    assert _leftovers(out) == []


def test_sample_equals_single_simulation(ref, spec_path):
    """Sample g = the same draw simulated alone by the spec's (modal) solver: bitwise in
    its lane (g - group start) % vmap_width at the spec's width, and to float64 rounding
    in a batch of one; and ETDRK4 at 2.5 us (converged to 0.1 %) agrees within 1 % RMS
    (a hard case: spur jumps, grade 8 at 2 N m, 16 kHz; docs/performance.md)."""
    from gearjax.dynamics.simulate import Simulator
    from gearjax.datasets.runner import _simulator
    from gearjax.dynamics.modal import ModalSolver
    from gearjax.mesh.deviations import ProfileErrorSpec

    out, _ = ref
    spec = D.load_spec(spec_path)
    assert spec.method == "modal"
    sig, _ = _arrays(out)
    sim = _simulator(spec, "bgu_spur_17_38")
    solver = ModalSolver(sim)
    g = 27                                          # grade 8, 15 rps, 2 N m, draw 3
    lab = spec.labels()
    key = jax.random.fold_in(jax.random.key(spec.seed), g)
    W = spec.vmap_width
    lane = (g - (g // spec.group_size) * spec.group_size) % W
    exc = sim.draw_excitations(jnp.stack([key] * W), ProfileErrorSpec(grade=int(lab["grade"][g]), source="bgu"))
    y = np.asarray(solver.run_batch(np.full(W, lab["speed_rps"][g]), np.full(W, lab["load_nm"][g]), exc))[lane]
    assert _same(y.astype(np.float32), sig[g])
    e1 = jax.tree_util.tree_map(lambda v: v[:1], exc)
    one = np.asarray(solver.run_batch([lab["speed_rps"][g]], [lab["load_nm"][g]], e1))[0]
    np.testing.assert_allclose(one, y, rtol=1e-6, atol=1e-6 * np.max(np.abs(y)))
    fine = Simulator(sim.train, fs_hz=spec.fs_hz, duration_s=spec.duration_s, settle_s=spec.settle_s,
                     channels=spec.channels, max_step_us=2.5)
    etd = np.asarray(fine.run(lab["speed_rps"][g], lab["load_nm"][g], jax.tree_util.tree_map(lambda v: v[0], exc)))
    assert np.max(np.abs(np.std(y, -1) / np.std(etd, -1) - 1.0)) < 1e-2


def test_chunk_size_invariance(ref, c4, work, spec_path):
    """Chunks of 4 (a multiple of vmap_width) and of 3 (blocks straddle chunk and group
    boundaries; the runner keeps every sample in its lane) give the same bits."""
    assert c4[1]["chunks"] == 8 and c4[1]["chunk_size"] == 4
    _assert_same_store(c4[0], ref[0])
    out = work / "c3.zarr"
    s3 = D.generate(D.load_spec(spec_path), out, chunk_size=3)
    assert s3["chunks"] == 11
    _assert_same_store(out, ref[0])


def test_invalid_draws_flagged(ref):
    out, summary = ref
    sig, valid = _arrays(out)
    assert summary["invalid"] == 2 and D.open_dataset(out).attrs["n_invalid"] == 2
    assert list(np.flatnonzero(~valid)) == [5, 20]
    assert np.all(np.isnan(sig[[5, 20]])) and np.all(np.isfinite(sig[valid]))
    seen = [b["sample"] for b in D.iter_batches(out, 6)]
    assert sorted(np.concatenate(seen).tolist()) == [i for i in range(32) if i not in (5, 20)]
    allb = list(D.iter_batches(out, 7, shuffle=True, seed=1, include_invalid=True))
    idx = np.concatenate([b["sample"] for b in allb])
    assert sorted(idx.tolist()) == list(range(32)) and idx.tolist() != list(range(32))
    b = allb[0]
    assert b["signals"].dtype == np.float32 and b["signals"].shape == (7, 2, 800)
    assert _same(b["signals"], sig[b["sample"]])
    assert b["preset"].dtype.kind == "U" and b["valid"].dtype == bool


def test_absurd_magnitude_is_invalid(spec_path):
    import dataclasses

    spec = dataclasses.replace(D.load_spec(spec_path), max_abs=1e-3, force_invalid_samples=())
    y, v = D.simulate_samples(spec, [0, 1])
    assert not v.any() and np.all(np.isnan(y))


def test_throughput_reported(ref):
    """kept_draw_seconds_per_s: samples x duration_s / simulation wall time, with the
    Simulator build and JAX compiles (measured, > 0 on a first run) left out."""
    s = ref[1]
    assert s["setup_and_compile_s"] > 0
    assert s["kept_draw_seconds_per_s_incl_compile"] == pytest.approx(32 * 0.05 / s["simulation_wall_s"], rel=1e-6)
    assert s["kept_draw_seconds_per_s"] == pytest.approx(
        32 * 0.05 / (s["simulation_wall_s"] - s["setup_and_compile_s"]), rel=1e-6)
    assert s["kept_draw_seconds_per_s"] > s["kept_draw_seconds_per_s_incl_compile"]


# ---------------------------------------------------------------- integrity
def _verify(capsys, store, *extra):
    rc = main(["dataset", "--verify", str(store), "--json", *extra])
    return rc, json.loads(capsys.readouterr().out)


def test_damaged_chunks_detected_and_recomputed(c4, ref, spec_path, work, capsys):
    """Deleted / truncated chunk files and a lost marker: the readers refuse the store
    naming the chunk, --verify reports each, --resume recomputes them (bit-identical).
    A chunk rewritten with other data (sizes consistent) fails its checksum: only the
    deep checks see it (iter_batches, --verify), and --verify --repair recomputes it."""
    store = work / "damaged.zarr"
    shutil.copytree(c4[0], store)
    files = {k: S.chunk_files(store, k) for k in (2, 3, 5, 6)}
    files[2]["signals"].unlink()                                   # deleted chunk
    sig5 = files[5]["signals"]
    sig5.write_bytes(sig5.read_bytes()[: sig5.stat().st_size // 2])  # truncated chunk
    (store / ".gearjax" / "done" / "000003.json").unlink()         # lost marker
    for reader in (lambda: D.open_dataset(store), lambda: next(D.iter_batches(store, 4))):
        with pytest.raises(ValueError, match=r"chunk 2 \(samples 8-11\): signals chunk file missing"):
            reader()
    _one_line_exit2(capsys, ["analyze", str(store), "--sample", "9"], "chunk 2 (samples 8-11)")
    rc, rep = _verify(capsys, store)
    assert rc == 1 and rep["failed"] == [2, 5] and rep["missing"] == [3] and rep["ok"] == 5
    assert "bytes" in rep["per_chunk"][5]["problem"] and rep["per_chunk"][3]["status"] == "missing"
    # a live writer's lock is respected; a dead one's is taken over
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        S.write_json(store / ".gearjax" / "lock.json", {"pid": sleeper.pid, "host": socket.gethostname()})
        argv = ["dataset", "--spec", str(spec_path), "--out", str(store), "--resume", "--quiet", "--json"]
        _one_line_exit2(capsys, argv, f"being written by process {sleeper.pid}")
    finally:
        sleeper.kill()
        sleeper.wait()
    assert main(argv) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["complete"] and s["chunks_recomputed"] == [2, 5] and s["samples_written_now"] == 12
    _assert_same_store(store, ref[0])
    assert _leftovers(store) == []
    # other data of a valid encoding, the marker's sizes made consistent: checksum only
    a, b = 24, 28
    before = json.loads((store / ".gearjax" / "done" / "000006.json").read_text())
    junk = np.full((4, 2, 800), 0.5, np.float32)
    S.write_chunk(store, 6, a, b, junk, np.ones(4, bool))
    rec = json.loads((store / ".gearjax" / "done" / "000006.json").read_text())
    S.write_json(store / ".gearjax" / "done" / "000006.json", {**before, "file_bytes": rec["file_bytes"]})
    D.open_dataset(store)                                          # sizes agree: the cheap check passes
    with pytest.raises(ValueError, match=r"chunk 6 \(samples 24-27\): checksum mismatch"):
        list(D.iter_batches(store, 8))
    rc, rep = _verify(capsys, store)
    assert rc == 1 and rep["failed"] == [6] and rep["per_chunk"][6]["problem"] == "checksum mismatch"
    rc, rep = _verify(capsys, store, "--repair", "--quiet")
    assert rc == 0 and rep["repaired"] == [6] and rep["complete"]
    _assert_same_store(store, ref[0])
    assert _verify(capsys, store)[0] == 0 and _leftovers(store) == []


def test_leftover_cleanup_respects_live_runs(work):
    out = work / "x.zarr"
    live = work / f".x.zarr.creating-{os.getpid()}-0000live"
    dead = work / f".x.zarr.creating-{_dead_pid()}-0000dead"
    for d in (live, dead):
        (d / "signals").mkdir(parents=True)
    assert S.remove_dead_leftovers(out) == [dead.name]
    assert live.is_dir() and not dead.exists()
    shutil.rmtree(live)


# ---------------------------------------------------------------- crash / resume
_HOOKED = textwrap.dedent("""
    import sys, time
    import gearjax.datasets.store as S
    from gearjax.cli.app import main
    where, n = sys.argv[1], int(sys.argv[2])
    def stall(*a, **k):
        print("stalled", flush=True)
        time.sleep(600)
    # the hooks replace the names in the store package's modules that call them
    if where == "creation":
        S._lock._publish = stall            # create_store's publication of the finished layout
    else:                                   # the n-th marker: its chunk's signals are written
        real, seen = S._markers.write_json, []
        def hooked(path, obj):
            if path.parent.name == "done":
                if len(seen) >= n:
                    stall()
                seen.append(path)
            return real(path, obj)
        S._markers.write_json = hooked
    sys.exit(main(["dataset", *sys.argv[3:]]))
""")


def _cli(args, env, hook=None):
    pre = [sys.executable, "-c", _HOOKED, *hook] if hook else [sys.executable, "-m", "gearjax"]
    return subprocess.Popen(pre + (["dataset"] if not hook else []) + list(args), env=env, cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _kill_when(p, ready, timeout=300):
    """SIGKILL p once ready() holds (it must still be running then)."""
    t0 = time.time()
    while time.time() - t0 < timeout and not ready() and p.poll() is None:
        time.sleep(0.02)
    assert p.poll() is None, f"finished before being killed: {p.communicate()}"
    p.send_signal(signal.SIGKILL)
    p.wait()


@pytest.mark.end_to_end          # five child processes and a Dask cluster: `make test-all`
def test_kills_then_resume_with_workers(ref, spec_path, work, jax_cache):
    """SIGKILL during the store's creation, between a chunk's signals and its marker,
    and during a chunk; finish with --resume --workers 2 (a LocalCluster of 2
    processes): bit-identical to the single-process reference, every sample written
    exactly once, earlier markers kept, nothing left behind."""
    out = work / "crash.zarr"
    done = out / ".gearjax" / "done"
    args = ["--spec", str(spec_path), "--out", str(out), "--chunk-size", "4", "--quiet"]
    # 1. killed while creating: a creation folder is left, no store
    p = _cli(args, jax_cache, hook=("creation", "0"))
    _kill_when(p, lambda: p.stdout.readline() == "stalled\n")
    assert not out.exists() and len(list(work.glob(".crash.zarr.creating-*"))) == 1
    # 2. killed after chunk 1's signals, before its marker (the dead run's leftovers go)
    p = _cli(args, jax_cache, hook=("marker", "1"))
    _kill_when(p, lambda: p.stdout.readline() == "stalled\n")
    assert not list(work.glob(".crash.zarr.creating-*"))
    assert sorted(f.name for f in done.glob("*.json")) == ["000000.json"]
    assert S.chunk_files(out, 1)["signals"].is_file()               # written, not recorded
    (done / f".000002.json.tmp-{_dead_pid()}-0000dead.json").write_text("{")   # a dead writer's temporary
    # 3. killed during a chunk of a --resume run
    p = _cli(args + ["--resume"], jax_cache)
    _kill_when(p, lambda: len(list(done.glob("*.json"))) >= 3)
    n = len(list(done.glob("*.json")))
    assert 3 <= n < 8
    with pytest.raises(ValueError, match="incomplete"):
        D.open_dataset(out)
    assert D.open_dataset(out, allow_incomplete=True).attrs["gearjax_status"] == "incomplete"
    before = {f.name: f.read_text() for f in done.glob("*.json")}
    # 4. finish on two worker processes
    p = _cli(["--spec", str(spec_path), "--out", str(out), "--resume", "--quiet", "--json", "--workers", "2"],
             jax_cache)
    so, se = p.communicate(timeout=400)
    assert p.returncode == 0, se
    summary = json.loads(so)
    assert summary["complete"] and summary["samples_resumed"] == 4 * n and summary["chunks_recomputed"] == []
    assert summary["samples_written_now"] == 32 - 4 * n
    recs = [json.loads(f.read_text()) for f in sorted(done.glob("*.json"))]
    assert [r["chunk"] for r in recs] == list(range(8))
    cover = np.concatenate([np.arange(r["start"], r["stop"]) for r in recs])
    assert sorted(cover.tolist()) == list(range(32))             # every sample exactly once
    assert all((done / k).read_text() == v for k, v in before.items())   # done chunks not redone
    assert summary["workers"] == 2 and p.pid not in {r["pid"] for r in recs if r["chunk"] >= n}
    _assert_same_store(out, ref[0])
    assert _leftovers(out) == []


# ---------------------------------------------------------------- CLI refusals
def _one_line_exit2(capsys, argv, match):
    t0 = time.perf_counter()
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert match in err, err
    assert time.perf_counter() - t0 < 30, "a refusal must come before any work"
    return err


def test_cli_refusals(ref, spec_path, work, capsys, tmp_path):
    out, _ = ref
    before = sorted(p.name for p in work.iterdir())
    stamp = {f: f.stat().st_mtime_ns for f in out.rglob("*")}
    _one_line_exit2(capsys, ["dataset", "--spec", str(spec_path), "--out", str(out)], "--resume")
    changed = tmp_path / "changed.toml"
    changed.write_text(TINY.replace("seed = 3", "seed = 4"))
    _one_line_exit2(capsys, ["dataset", "--spec", str(changed), "--out", str(out), "--resume"], "different spec")
    _one_line_exit2(capsys, ["dataset", "--spec", str(spec_path), "--out", str(out), "--resume",
                             "--chunk-size", "4"], "chunk size")
    alien = tmp_path / "alien.zarr"
    alien.mkdir()
    (alien / "x").write_text("not mine")
    _one_line_exit2(capsys, ["dataset", "--spec", str(spec_path), "--out", str(alien)], "not a gearjax")
    _one_line_exit2(capsys, ["dataset", "--spec", str(spec_path), "--out", str(alien), "--resume"], "not a gearjax")
    _one_line_exit2(capsys, ["dataset", "--verify", str(alien)], "not a gearjax")
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    _one_line_exit2(capsys, ["dataset", "--spec", str(spec_path), "--out", str(blocker / "s.zarr")],
                    "not a directory")
    _one_line_exit2(capsys, ["dataset", "--spec", str(spec_path), "--out", str(tmp_path / "no" / "s.zarr")],
                    "does not exist")
    _one_line_exit2(capsys, ["dataset", "--spec", str(spec_path), "--out", "/proc/s.zarr"], "not writable")
    bad = tmp_path / "bad.toml"
    new = str(tmp_path / "n.zarr")
    for text, key in (("presets = [", "malformed"), (TINY + "\nextra = 2\n", "extra: unknown key"),
                      (TINY.replace("fs_hz", "fs_Hz"), "fs_Hz: unknown key (did you mean 'fs_hz'?)"),
                      (TINY.replace("draws = 4", "draws = -1"), "draws"),
                      (TINY.replace("grades = [5, 8]", "grades = []"), "grades"),
                      (TINY.replace("draws = 4", "draws = 1e9"), "draws = 1000000000 is outside its valid range"),
                      # 4e9 samples: keys addressable, but neither their labels nor signals fit here
                      (TINY.replace("draws = 4", "draws = 500_000_000"), "on this machine (4000000000 samples"),
                      # one 30000 s sample and its solves (~1.2 TB) do not fit in memory
                      (TINY.replace("duration_s = 0.05", "duration_s = 30000.0"),
                       "duration_s = 30000.0 is outside its valid range (0, ")):
        bad.write_text(text)
        _one_line_exit2(capsys, ["dataset", "--spec", str(bad), "--out", new], key)
    _one_line_exit2(capsys, ["dataset", "--spec", str(tmp_path / "missing.toml"), "--out", new], "does not exist")
    _one_line_exit2(capsys, ["dataset", "--spec", str(spec_path), "--out", new, "--chunk-size", "0"],
                    "--chunk-size = 0 is outside its valid range [1, 32]")
    _one_line_exit2(capsys, ["dataset", "--spec", str(spec_path), "--out", new, "--chunk-size", "1000000000"],
                    "--chunk-size = 1000000000 is outside its valid range [1, 32]")
    _one_line_exit2(capsys, ["dataset", "--spec", str(spec_path), "--out", new, "--workers", "0"], "--workers = 0")
    _one_line_exit2(capsys, ["dataset", "--verify", str(out), "--out", new], "cannot be combined with --verify")
    _one_line_exit2(capsys, ["dataset", "--out", new], "--spec is required")
    _one_line_exit2(capsys, ["analyze", str(out), "--sample", "5"], "--sample = 5: an invalid draw")
    _one_line_exit2(capsys, ["analyze", str(out), "--sample", "32"], "--sample = 32 is outside its valid range [0, 31]")
    with dask.config.set({"distributed.comm.timeouts.connect": "2s"}):
        _one_line_exit2(capsys, ["dataset", "--spec", str(spec_path), "--out", new, "--scheduler",
                                 "tcp://127.0.0.1:9"], "--scheduler tcp://127.0.0.1:9: cannot connect")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["alien.zarr", "bad.toml", "changed.toml", "file.txt"]
    assert sorted(p.name for p in work.iterdir()) == before
    assert {f: f.stat().st_mtime_ns for f in out.rglob("*")} == stamp


def test_resume_complete_store_is_noop(ref, spec_path, capsys):
    out, _ = ref
    rc = main(["dataset", "--spec", str(spec_path), "--out", str(out), "--resume", "--quiet", "--json"])
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and s["complete"] and s["samples_written_now"] == 0 and s["invalid"] == 2
    assert s["samples_resumed"] == 32 and s["kept_draw_seconds_per_s"] is None
    assert _leftovers(out) == []


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity") or len(os.sched_getaffinity(0)) < 2,
                    reason="needs Linux CPU affinity and two cores")
def test_local_workers_are_pinned_one_per_core():
    """With as many local workers as cores, worker i runs every thread on core i mod cores
    (runner._pin_worker; with XLA's intra-op threads off, benchmarks/bench_runner.py: khk
    1 024 x 1 s on 2 workers 26.5 -> 38.3 kept draw-s/s). Run in a child process, which it
    pins (a thread started before the call is moved too)."""
    code = textwrap.dedent("""
        import json, os, threading, time, types
        from gearjax.datasets.runner import _cores, _pin_worker
        ev = threading.Event()
        seen = {}
        def other():
            ev.wait(); seen["thread"] = sorted(os.sched_getaffinity(0))
        t = threading.Thread(target=other); t.start(); time.sleep(0.05)
        _pin_worker(types.SimpleNamespace(name=3))
        ev.set(); t.join()
        c = _cores()
        print(json.dumps([sorted(os.sched_getaffinity(0)), seen["thread"], c[3 % len(c)]]))
    """)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    main_cores, thread_cores, want = json.loads(p.stdout)
    assert main_cores == [want] and thread_cores == [want]
