"""Store integrity (issue 40): every file of a finished store against its manifest.

One store (tests/tiny_spec.py's spec in chunks of 16, test_datasets' reference store: the
same compiled programs) is built once; each case damages a fresh copy of it. Damage kinds:
a deleted label array, a flipped byte in a label chunk or the time coordinate, a deleted
chunk marker of a finished store, an edited `shape` in signals/zarr.json, an edited root
attribute; and 50 random bytes of random files. `--verify` must name what is wrong and exit
1, the readers must raise ValueError naming the array and chunk, `--repair` must restore the
store bit for bit (or refuse, naming what it cannot recompute).
"""
import json
import shutil
import time

import numpy as np
import pytest

import gearjax.datasets as D
from gearjax.cli.app import main
from gearjax.datasets import store as S
from tiny_spec import CHUNK, TINY


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    out = tmp_path_factory.mktemp("integrity") / "pristine.zarr"
    D.generate(D.DatasetSpec.from_toml(TINY), out, chunk_size=CHUNK)
    return out


@pytest.fixture
def store(pristine, tmp_path):
    """A fresh copy of the pristine store."""
    dst = tmp_path / "S.zarr"
    shutil.copytree(pristine, dst)
    return dst


def _files(store):
    return {p.relative_to(store).as_posix(): p.read_bytes() for p in sorted(store.rglob("*")) if p.is_file()}


def _verify(capsys, store, *extra):
    rc = main(["dataset", "--verify", str(store), "--json", *extra])
    return rc, json.loads(capsys.readouterr().out)


def _one_line_exit2(capsys, argv, *match):
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
    for m in match:
        assert m in err, err
    return err


def _read(store):
    """What a user reads: open_dataset's labels, coordinates and attributes, and every
    sample's signals and labels through iter_batches (the checked reader)."""
    ds = D.open_dataset(store)
    out = {f"coord {k}": np.asarray(v.values) for k, v in ds.coords.items()}
    out["attrs"] = dict(ds.attrs)
    out["shape"] = ds["signals"].shape
    out["ds signals"], out["ds valid"] = ds["signals"].values, ds["valid"].values
    for b in D.iter_batches(store, 32, include_invalid=True):
        out.update({f"batch {k}": v for k, v in b.items()})
    return out


def _same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        if k == "attrs" or k == "shape":
            assert a[k] == b[k], k
        elif a[k].dtype.kind == "f":
            assert np.array_equal(a[k].view(np.uint8), b[k].view(np.uint8)), k    # bitwise, NaN included
        else:
            assert np.array_equal(a[k], b[k]), k


@pytest.fixture(scope="module")
def truth(pristine):
    return _read(pristine)


def _readers_refuse(store, *match):
    for reader in (lambda: D.open_dataset(store), lambda: next(D.iter_batches(store, 4))):
        with pytest.raises(ValueError) as e:
            reader()
        for m in match:
            assert m in str(e.value), str(e.value)


def _repaired(capsys, store, pristine, truth, restored):
    """--verify --repair exits 0, restores `restored` and the store's files bit for bit
    (the markers' times and pids of recomputed chunks aside), and a second --verify is clean."""
    rc, rep = _verify(capsys, store, "--repair", "--quiet")
    assert rc == 0 and rep["complete"] and rep["remaining"] == [], rep
    assert set(rep["files_restored"]) == set(restored), rep["files_restored"]
    got, want = _files(store), _files(pristine)
    assert got.keys() == want.keys()
    differ = [k for k in want if got[k] != want[k]]
    for k in differ:                                   # only the markers of recomputed chunks...
        assert k.startswith(".gearjax/done/") or k == ".gearjax/manifest.json", k
        a, b = json.loads(got[k]), json.loads(want[k])
        if k.startswith(".gearjax/done/"):             # ...and only in their times and pid
            drop = ("task_s", "setup_s", "sim_s", "compile_s", "pid", "started_unix_s", "simulated_unix_s")
            assert {x: v for x, v in a.items() if x not in drop} == {x: v for x, v in b.items() if x not in drop}
    _same(_read(store), truth)
    assert _verify(capsys, store)[0] == 0
    return rep


def test_pristine_store_and_manifest(pristine, capsys):
    """Verify passes a fresh store; its manifest lists every file but itself with its SHA-256."""
    rc, rep = _verify(capsys, pristine)
    assert rc == 0 and rep["complete"] and rep["problems"] == [] and rep["ok"] == 2
    man = json.loads((pristine / ".gearjax" / "manifest.json").read_text())
    files = _files(pristine)
    assert set(man["files"]) == set(files) - {".gearjax/manifest.json"}
    import hashlib

    assert all(man["files"][k] == [len(v), hashlib.sha256(v).hexdigest()] for k, v in files.items()
               if k in man["files"])
    assert man["arrays"]["signals"] == {"shape": [32, 2, 800], "chunks": [16, 2, 800], "dtype": "float32"}
    assert man["attributes"]["spec_json"] == D.open_dataset(pristine).attrs["spec_json"]


def test_deleted_label_array(store, pristine, truth, capsys):
    """Case 1: `rm -r S.zarr/grade` read as grade = 0 everywhere and passed verify."""
    shutil.rmtree(store / "grade")
    rc, rep = _verify(capsys, store)
    assert rc == 1 and not rep["complete"]
    assert any(p.startswith("label grade: deleted") for p in rep["problems"]), rep["problems"]
    _readers_refuse(store, "label grade", "grade/zarr.json")
    _one_line_exit2(capsys, ["analyze", str(store)], "label grade")
    _repaired(capsys, store, pristine, truth, ["grade/c/0", "grade/zarr.json"])
    assert list(D.open_dataset(store)["grade"].values[:16]) == [5] * 16


@pytest.mark.parametrize("rel, what", [("speed_rps/c/0", "label speed_rps: chunk 0 (speed_rps/c/0)"),
                                       ("time/c/0", "coordinate time: chunk 0 (time/c/0)")])
def test_flipped_byte_in_label_or_coordinate_chunk(store, pristine, truth, capsys, rel, what):
    """Case 2: one byte flipped in a label chunk or the time coordinate's chunk: verify
    passed, the readers raised a raw Zstd RuntimeError."""
    p = store / rel
    b = bytearray(p.read_bytes())
    b[len(b) // 2] ^= 0xFF
    p.write_bytes(bytes(b))
    rc, rep = _verify(capsys, store)
    assert rc == 1 and any(x.startswith(what) for x in rep["problems"]), rep["problems"]
    _readers_refuse(store, what)
    _one_line_exit2(capsys, ["analyze", str(store)], what)
    _repaired(capsys, store, pristine, truth, [rel])


def test_flipped_byte_in_signals_chunk(store, capsys):
    """open_dataset's lazy signals are checked chunk by chunk when computed: the damaged
    chunk raises ValueError naming it (never a codec error), the others read; analyze too."""
    p = store / "signals" / "c" / "1" / "0" / "0"
    b = bytearray(p.read_bytes())
    b[len(b) // 2] ^= 0x5A
    p.write_bytes(bytes(b))
    ds = D.open_dataset(store)                      # sizes agree: opening is cheap
    assert np.isfinite(ds.isel(sample=3)["signals"].values).all()
    with pytest.raises(ValueError, match=r"chunk 1 \(samples 16-31\): checksum mismatch"):
        ds.isel(sample=20)["signals"].values
    _one_line_exit2(capsys, ["analyze", str(store), "--sample", "17"], "chunk 1 (samples 16-31)")
    rc, rep = _verify(capsys, store)
    assert rc == 1 and rep["failed"] == [1] and any("signals/c/1/0/0" in x for x in rep["problems"])


def test_deleted_marker_on_finished_store(store, pristine, truth, capsys):
    """Case 3: a chunk's marker deleted on a finished store: verify said "1 missing;
    complete" and exited 0. The store is not complete; --repair recomputes the chunk."""
    (store / ".gearjax" / "done" / "000001.json").unlink()
    rc, rep = _verify(capsys, store)
    assert rc == 1 and not rep["complete"] and rep["missing"] == [1] and rep["ok"] == 1
    assert "marker of chunk 1 (.gearjax/done/000001.json): missing" in rep["problems"]
    _readers_refuse(store, "chunk 1 (samples 16-31): not recorded (no marker)")
    rep = _repaired(capsys, store, pristine, truth, [".gearjax/done/000001.json"])
    assert rep["repaired"] == [1]


def test_edited_shape_in_array_metadata(store, pristine, truth, capsys):
    """Case 4a: `shape` edited in signals/zarr.json (plain zarr then reads another shape)."""
    import zarr

    p = store / "signals" / "zarr.json"
    doc = json.loads(p.read_text())
    doc["shape"] = [32, 2, 801]
    p.write_text(json.dumps(doc, indent=2))
    assert zarr.open_array(str(store / "signals"), mode="r").shape == (32, 2, 801)
    rc, rep = _verify(capsys, store)
    want = "array signals: metadata (signals/zarr.json): shape [32, 2, 801], the manifest says [32, 2, 800]"
    assert rc == 1 and want in rep["problems"], rep["problems"]
    _readers_refuse(store, want)
    _repaired(capsys, store, pristine, truth, ["signals/zarr.json"])


def test_edited_root_attribute(store, pristine, truth, capsys):
    """Case 4b: `spec_json` edited in the root attributes (xarray users see attributes
    that no longer match the data)."""
    p = store / "zarr.json"
    doc = json.loads(p.read_text())
    doc["attributes"]["spec_json"] = doc["attributes"]["spec_json"].replace('"seed": 3', '"seed": 4')
    assert doc["attributes"]["spec_json"] != json.loads(p.read_text())["attributes"]["spec_json"]
    p.write_text(json.dumps(doc, indent=2))
    rc, rep = _verify(capsys, store)
    want = "root metadata (zarr.json: attributes, consolidated metadata): attribute spec_json differs from the manifest"
    assert rc == 1 and want in rep["problems"], rep["problems"]
    _readers_refuse(store, want)
    _repaired(capsys, store, pristine, truth, ["zarr.json"])


def test_repair_refuses_what_it_cannot_recompute(store, capsys):
    """The store's spec (.gearjax/store.json) is the source of every recomputation: a
    damaged one is refused by --repair (one line naming it, exit 2) before anything is
    written; and a file of an array the spec does not define likewise."""
    p = store / ".gearjax" / "store.json"
    p.write_text(p.read_text().replace('"seed": 3', '"seed": 4'))
    before = _files(store)
    rc, rep = _verify(capsys, store)
    assert rc == 1 and any(x.startswith("store identity and spec (.gearjax/store.json)") for x in rep["problems"])
    _one_line_exit2(capsys, ["dataset", "--verify", str(store), "--repair", "--quiet"],
                    ".gearjax/store.json", "cannot be recomputed")
    with pytest.raises(ValueError, match=r"store\.json\): content differs .* it cannot be repaired: rebuild"):
        D.open_dataset(store)
    assert _files(store) == before


def test_repair_refuses_unknown_array(store, capsys):
    (store / "features").mkdir()
    (store / "features" / "zarr.json").write_text("{}")
    rc, rep = _verify(capsys, store)
    assert rc == 1 and "label features: metadata (features/zarr.json): not in the manifest (not part of the store " \
                       "as it was completed)" in rep["problems"]
    before = _files(store)
    _one_line_exit2(capsys, ["dataset", "--verify", str(store), "--repair"], "features/zarr.json",
                    "not recomputable from the spec")
    assert _files(store) == before


def test_random_byte_corruption(pristine, truth, tmp_path):
    """50 times: one random byte of one random file of a fresh copy XORed with a random
    non-zero value. Each must be detected by verify (a problem naming the file) or be
    harmless (verify clean and everything read identical to the pristine store); and the
    readers either refuse (ValueError) or read the pristine data (never another error,
    never other data). With the manifest every file of a finished store is covered, so
    no harmless kind is expected (the files that cannot matter, the writer's lock and
    killed writers' temporaries, exist only while a writer runs: docs/datasets.md)."""
    rng = np.random.default_rng(40)
    names = sorted(_files(pristine))
    detected, harmless, refused = [], [], 0
    t0 = time.perf_counter()
    for trial in range(50):
        rel = names[rng.integers(len(names))]
        dst = tmp_path / f"r{trial}.zarr"
        shutil.copytree(pristine, dst)
        p = dst / rel
        b = bytearray(p.read_bytes())
        b[int(rng.integers(len(b)))] ^= int(rng.integers(1, 256))
        p.write_bytes(bytes(b))
        rep = D.verify(dst)
        if rep["complete"]:
            _same(_read(dst), truth)
            harmless.append(rel)
        else:
            said = " ".join(rep["problems"] + [str(r["problem"]) for r in rep["per_chunk"]])
            assert rel in said, (rel, rep["problems"])
            detected.append(rel)
            try:
                got = _read(dst)
            except ValueError:
                refused += 1
            else:
                _same(got, truth)
        shutil.rmtree(dst)
    print(f"\n50 random byte corruptions: {len(detected)} detected by verify ({refused} refused by the readers, "
          f"the others read identical), {len(harmless)} harmless; {len(set(detected + harmless))} distinct files; "
          f"{time.perf_counter() - t0:.1f} s")
    assert len(detected) + len(harmless) == 50 and harmless == []
    assert len(set(detected)) >= 15                    # the draw reached most kinds of files
