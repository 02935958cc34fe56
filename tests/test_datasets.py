"""Dataset generation: spec validation, store layout, reproducibility, resume, workers."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearjax.datasets as D
from gearjax.cli.app import main

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "scripts" / "specs" / "small.toml"

# A short version of the small spec (same grid shape, 0.05 s signals) for the heavy tests.
TINY = """
presets = ["bgu_spur_17_38"]
speeds_rps = [10.0, 15.0]
loads_nm = [2.0, 5.0]
grades = [5, 8]
draws = 4
duration_s = 0.05
settle_s = 0.01
fs_hz = 16000.0
channels = ["vertical", "horizontal"]
seed = 3

[advanced]
vmap_width = 4
force_invalid_samples = [5, 20]
"""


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
    summary = D.generate(D.load_spec(spec_path), out, chunk_size=16)
    return out, summary


@pytest.fixture(scope="module")
def jax_cache(work):
    """Environment for child processes: a shared persistent compilation cache."""
    env = dict(os.environ, JAX_COMPILATION_CACHE_DIR=str(work / "jaxcache"),
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0", JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0",
               PYTHONPATH=str(ROOT))
    return env


def _arrays(path):
    ds = D.open(path)
    return ds["signals"].values, ds["valid"].values


def _same(a, b):
    """Bitwise equality of two float32 arrays, NaN included."""
    return np.array_equal(a.view(np.uint32), b.view(np.uint32))


# ---------------------------------------------------------------- spec
def test_small_spec_valid():
    s = D.load_spec(SMALL)
    assert s.n_samples == 2 * 2 * 2 * 8 and s.n_time == 4000
    assert s.fs_hz >= 6 * 17 * max(s.speeds_rps)
    assert D.DatasetSpec.from_toml(s.to_toml()) == s


@pytest.mark.parametrize("text, key", [
    ("presets = [", "malformed"),
    (TINY + "\nbogus = 1\n", "bogus"),
    (TINY.replace("[advanced]", "[advanced]\nwidth = 3"), "advanced.width"),
    (TINY.replace('speeds_rps = [10.0, 15.0]', 'speeds_rps = []'), "speeds_rps"),
    (TINY.replace("draws = 4", "draws = -2"), "draws"),
    (TINY.replace("draws = 4", 'draws = "many"'), "draws"),
    (TINY.replace("loads_nm = [2.0, 5.0]", "loads_nm = [2.0, -5.0]"), "loads_nm[1]"),
    (TINY.replace("grades = [5, 8]", "grades = [5, 13]"), "grades[1]"),
    (TINY.replace("fs_hz = 16000.0", "fs_hz = 1000.0"), "fs_hz"),
    (TINY.replace('"horizontal"]', '"sideways"]'), "channels"),
    (TINY.replace('force_invalid_samples = [5, 20]', 'force_invalid_samples = [99]'), "force_invalid_samples[0]"),
])
def test_bad_spec(text, key):
    with pytest.raises(ValueError, match=key.replace("[", r"\[").replace("]", r"\]")):
        D.DatasetSpec.from_toml(text)


# ---------------------------------------------------------------- store
def test_store_layout_and_labels(ref, spec_path):
    out, summary = ref
    spec = D.load_spec(spec_path)
    assert summary["complete"] and summary["samples"] == spec.n_samples == 32
    ds = D.open(out)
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


def test_sample_equals_single_simulation(ref, spec_path):
    """Sample g = the same draw simulated alone: bitwise at the spec's vmap width,
    and to float64 rounding with a single (unbatched) `Simulator.run`."""
    from gearjax.mesh.deviations import ProfileErrorSpec

    out, _ = ref
    spec = D.load_spec(spec_path)
    sig, _ = _arrays(out)
    sim = D._simulator(spec, "bgu_spur_17_38")
    g = 27                                          # grade 8, 15 rps, 2 N m, draw 3
    lab = spec.labels()
    key = jax.random.fold_in(jax.random.key(spec.seed), g)
    keys = jnp.stack([key] * spec.vmap_width)
    exc = sim.draw_excitations(keys, ProfileErrorSpec(grade=int(lab["grade"][g]), source="bgu"))
    W = spec.vmap_width
    y = np.asarray(sim.run_batch(jnp.full(W, lab["speed_rps"][g]), jnp.full(W, lab["load_nm"][g]), exc))[0]
    assert _same(y.astype(np.float32), sig[g])
    one = np.asarray(sim.run(lab["speed_rps"][g], lab["load_nm"][g], jax.tree_util.tree_map(lambda v: v[0], exc)))
    np.testing.assert_allclose(one, y, rtol=1e-6, atol=1e-6 * np.max(np.abs(y)))


def test_chunk_size_invariance(ref, spec_path, work):
    out4 = work / "c4.zarr"
    s = D.generate(D.load_spec(spec_path), out4, chunk_size=4)
    assert s["chunks"] == 8
    a, va = _arrays(ref[0])
    b, vb = _arrays(out4)
    assert _same(a, b) and np.array_equal(va, vb)


def test_invalid_draws_flagged(ref):
    out, summary = ref
    sig, valid = _arrays(out)
    assert summary["invalid"] == 2 and D.open(out).attrs["n_invalid"] == 2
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


# ---------------------------------------------------------------- crash / resume
def _cli(args, env, **kw):
    return subprocess.Popen([sys.executable, "-m", "gearjax", "dataset", *args], env=env, cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def test_kill_resume_and_workers(ref, spec_path, work, jax_cache):
    """SIGKILL the CLI after 1, 2, 3 new chunk markers; finish with --resume --workers 2
    (a LocalCluster of 2 processes): bit-identical to the single-process reference store,
    every sample written exactly once (one marker per chunk, earlier markers kept)."""
    out = work / "crash.zarr"
    done = out / ".gearjax" / "done"
    counts = []
    for i in range(3):
        stop_at = (counts[-1] if counts else 0) + 1
        args = ["--spec", str(spec_path), "--out", str(out), "--chunk-size", "4", "--quiet"]
        p = _cli(args + (["--resume"] if i else []), jax_cache)
        t0 = time.time()
        while time.time() - t0 < 240:
            if done.is_dir() and len(list(done.glob("*.json"))) >= stop_at:
                break
            if p.poll() is not None:
                break
            time.sleep(0.02)
        assert p.poll() is None, f"finished before being killed: {p.communicate()}"
        p.send_signal(signal.SIGKILL)
        p.wait()
        n = len(list(done.glob("*.json")))
        counts.append(n)
        with pytest.raises(ValueError, match="incomplete"):
            D.open(out)
        assert D.open(out, allow_incomplete=True).attrs["gearjax_status"] == "incomplete"
    assert counts[0] >= 1 and counts[1] > counts[0] and counts[2] > counts[1] and counts[-1] < 8
    before = {f.name: f.read_text() for f in done.glob("*.json")}
    p = _cli(["--spec", str(spec_path), "--out", str(out), "--resume", "--quiet", "--json", "--workers", "2"],
             jax_cache)
    so, se = p.communicate(timeout=300)
    assert p.returncode == 0, se
    summary = json.loads(so)
    assert summary["complete"] and summary["samples_resumed"] == 4 * counts[-1]
    assert summary["samples_written_now"] == 32 - 4 * counts[-1]
    recs = [json.loads(f.read_text()) for f in sorted(done.glob("*.json"))]
    assert [r["chunk"] for r in recs] == list(range(8))
    cover = np.concatenate([np.arange(r["start"], r["stop"]) for r in recs])
    assert sorted(cover.tolist()) == list(range(32))             # every sample exactly once
    assert all((done / k).read_text() == v for k, v in before.items())   # done chunks not redone
    assert summary["workers"] == 2 and p.pid not in {r["pid"] for r in recs}
    a, va = _arrays(ref[0])
    b, vb = _arrays(out)
    assert _same(a, b) and np.array_equal(va, vb)
    assert not list(out.parent.glob(".crash.zarr.creating-*"))


# ---------------------------------------------------------------- CLI refusals
def _one_line_exit2(capsys, argv, match):
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert match in err, err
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
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    _one_line_exit2(capsys, ["dataset", "--spec", str(spec_path), "--out", str(blocker / "s.zarr")],
                    "not a directory")
    _one_line_exit2(capsys, ["dataset", "--spec", str(spec_path), "--out", str(tmp_path / "no" / "s.zarr")],
                    "does not exist")
    _one_line_exit2(capsys, ["dataset", "--spec", str(spec_path), "--out", "/proc/s.zarr"], "not writable")
    bad = tmp_path / "bad.toml"
    for text, key in (("presets = [", "malformed"), (TINY + "\nextra = 2\n", "extra"),
                      (TINY.replace("draws = 4", "draws = -1"), "draws"),
                      (TINY.replace("grades = [5, 8]", "grades = []"), "grades")):
        bad.write_text(text)
        _one_line_exit2(capsys, ["dataset", "--spec", str(bad), "--out", str(tmp_path / "n.zarr")], key)
    _one_line_exit2(capsys, ["dataset", "--spec", str(tmp_path / "missing.toml"), "--out",
                             str(tmp_path / "n.zarr")], "does not exist")
    _one_line_exit2(capsys, ["dataset", "--spec", str(spec_path), "--out", str(tmp_path / "n.zarr"),
                             "--chunk-size", "0"], "chunk-size")
    assert not (tmp_path / "n.zarr").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["alien.zarr", "bad.toml", "changed.toml", "file.txt"]
    assert sorted(p.name for p in work.iterdir()) == before
    assert {f: f.stat().st_mtime_ns for f in out.rglob("*")} == stamp


def test_resume_complete_store_is_noop(ref, spec_path, capsys):
    out, _ = ref
    rc = main(["dataset", "--spec", str(spec_path), "--out", str(out), "--resume", "--quiet", "--json"])
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and s["complete"] and s["samples_written_now"] == 0 and s["invalid"] == 2
