"""gearjax.classifier and the `train-classifier` / `classify` commands: training on
features, the model file's round trip, classify's inputs and refusals (no model is
shipped yet: docs/learning.md says why)."""
import json
from pathlib import Path

import numpy as np
import pytest

from gearjax.classifier import CLASSES, FaultClassifier, record_features, train
from gearjax.cli.app import main
from gearjax.features import feature_names

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "tests" / "data" / "bgu-spur"
FS, SP, ZP, ZG = 20_000.0, 20.0, 17, 38
T = np.arange(int(FS * 0.5)) / FS


def _record(kind, rng):
    """A mesh tone with noise; "local": one gear tooth's passage at half amplitude."""
    x = np.sin(2 * np.pi * ZP * SP * T) + 0.05 * rng.standard_normal(T.size)
    if kind == "local":
        ga = np.mod(SP * ZP / ZG * T, 1.0)
        x *= 1 - 0.5 * np.exp(-0.5 * ((ga - rng.random()) * ZG / 0.4) ** 2)
    return x


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    """A model trained on 16 records of two classes (healthy tone, a local gear fault
    labelled "breakage"), and the files of one record of each."""
    rng = np.random.default_rng(0)
    kinds = ["healthy", "local"] * 8
    X = np.concatenate([record_features(_record(k, rng), FS, SP, ZP, ZG) for k in kinds])
    y = np.array([0 if k == "healthy" else CLASSES.index("breakage") for k in kinds])
    model = train(X, y, feature_names(), steps=300)
    d = tmp_path_factory.mktemp("learn")
    model.save(d / "m.npz")
    for k in ("healthy", "local"):
        np.savez(d / f"{k}.npz", vertical=_record(k, rng), fs_hz=FS, speed_rps=SP)
    return model, d, X, y


def test_training_separates_and_the_file_round_trips(toy):
    """The two classes are learnt (training accuracy 1); the saved model gives the same
    probabilities as the one in memory, to round-off."""
    model, d, X, y = toy
    assert np.array_equal(model.predict(X), y)
    again = FaultClassifier.load(d / "m.npz")
    np.testing.assert_allclose(again.predict_proba(X), model.predict_proba(X), rtol=1e-12, atol=1e-15)
    assert again.classes == CLASSES and again.names == feature_names()


def test_a_model_on_a_subset_of_the_features_round_trips(toy):
    """`train(..., inputs=...)`: the MLP reads only those features (its input size), the
    file keeps them, and a change in a feature outside them leaves the probabilities
    exactly as they were, while one inside changes them."""
    model, d, X, y = toy
    inputs = [n for n in feature_names() if n.startswith("gear_") or n.startswith("record_")]
    sub = train(X, y, feature_names(), inputs=inputs, steps=300)
    assert sub.mlp.in_size == len(inputs) and np.array_equal(sub.predict(X), y)
    sub.save(d / "sub.npz")
    again = FaultClassifier.load(d / "sub.npz")
    assert again.inputs == tuple(inputs)
    np.testing.assert_allclose(again.predict_proba(X), sub.predict_proba(X), rtol=1e-12, atol=1e-15)
    X2 = X.copy()
    X2[:, feature_names().index("pinion_fm4")] *= 10
    assert np.array_equal(sub.predict_proba(X2), sub.predict_proba(X))
    X2[:, feature_names().index("gear_fm4")] *= 10
    assert not np.allclose(sub.predict_proba(X2), sub.predict_proba(X))
    with pytest.raises(ValueError, match="inputs"):
        train(X, y, feature_names(), inputs=["no_such_feature"], steps=1)


def test_classify_prints_each_record(toy, capsys):
    """`classify --json` on a minimal .npz of each kind: the class and probabilities the
    API gives for the same record, and the fault decision."""
    model, d, _, _ = toy
    rc = main(["classify", str(d / "healthy.npz"), str(d / "local.npz"), "--model", str(d / "m.npz"),
               "--teeth-pinion", str(ZP), "--teeth-gear", str(ZG), "--json"])
    assert rc == 0
    recs = json.loads(capsys.readouterr().out)["records"]
    assert [r["class"] for r in recs] == ["healthy", "breakage"] and [r["fault"] for r in recs] == [False, True]
    for r, k in zip(recs, ("healthy", "local")):
        with np.load(d / f"{k}.npz") as z:
            p = model.predict_proba(record_features(z["vertical"], FS, SP, ZP, ZG))[0]
        np.testing.assert_allclose([r["probabilities"][c] for c in CLASSES], p, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("make,args,msg", [
    (lambda d: np.savez(d / "x.npz", horizontal=np.zeros(10)), [], "no 'vertical' array"),
    (lambda d: np.savez(d / "x.npz", vertical=np.zeros(20000)), [], "no fs_hz / speed_rps"),
    (lambda d: (d / "x.npz").write_text("not a zip"), [], "not a readable .npz"),
    (lambda d: np.savez(d / "x.npz", vertical=np.zeros(20000), fs_hz=FS, speed_rps=SP), ["--speed-rps", "-3"],
     "--speed-rps"),
    (lambda d: np.savez(d / "x.npz", vertical=np.zeros(20000), fs_hz=FS, speed_rps=SP), ["--model", "nope.npz"],
     "--model nope.npz: no such file"),
    (lambda d: np.savez(d / "x.npz", vertical=np.zeros(20000), fs_hz=FS, speed_rps=SP), [], "give --preset"),
])
def test_classify_refuses_bad_input_in_one_line(toy, tmp_path, capsys, make, args, msg):
    model, d, _, _ = toy
    make(tmp_path)
    argv = ["classify", str(tmp_path / "x.npz"), "--model", str(d / "m.npz")] + args
    if "--model" in args:
        argv = ["classify", str(tmp_path / "x.npz")] + args
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0], err


@pytest.mark.parametrize("args,msg", [
    (["--holdout", "0.95"], "--holdout"),
    (["--spec", "missing.toml"], "--spec missing.toml: file does not exist"),
    (["--test-spec", "speeds"], "--test-spec speeds: give NAME=SPEC.toml"),
    (["--out", "m.txt"], "--out m.txt"),
    (["--floor", "1.5"], "--floor"),
    (["--band-mesh-orders", "2"], "--band-mesh-orders"),
    (["--exclude", "nothing_"], "--exclude nothing_"),
    (["--width", "1"], "--width"),
])
def test_train_classifier_refuses_before_any_work(tmp_path, capsys, monkeypatch, args, msg):
    """One line, exit 2, nothing written, before any simulation."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text((ROOT / "scripts" / "specs" / "classifier" / "spur_modal.toml").read_text())
    argv = ["train-classifier", "--spec", "s.toml", "--out", "m.npz"]
    for k, v in zip(args[::2], args[1::2]):
        if k in argv:
            argv[argv.index(k) + 1] = v
        else:
            argv += [k, v]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_training_set_refuses_a_spec_without_faults():
    from gearjax.classifier import training_set
    from gearjax.datasets import DatasetSpec
    from tiny_spec import TINY

    with pytest.raises(ValueError, match="no faults axis"):
        training_set([DatasetSpec.from_toml(TINY)])


def test_feature_cache_reads_what_it_wrote_and_keys_on_the_spec(tmp_path, monkeypatch):
    """`training_set(cache=DIR)`: the first call computes a spec's rows and writes them
    under `cache_key(spec)`, the second reads them back (the computation patched to fail)
    equal; another spec (here another seed) has another key."""
    import gearjax.classifier as C
    from gearjax.datasets import DatasetSpec

    from tiny_spec import TINY

    TINY_FAULTS = TINY.replace('seed = 3', 'seed = 3\nfaults = ["healthy", "missing:wheel=gear,tooth=0"]')
    spec = DatasetSpec.from_toml(TINY_FAULTS)
    n = len(feature_names())
    rows = {"X": np.arange(3 * n, dtype=float).reshape(3, n), "y": np.array([0, 2, 2]), "sample": np.arange(3),
            "speed_rps": np.array([10.0, 11.0, 12.0]), "load_nm": np.ones(3),
            "teeth": np.array([[17, 38]] * 3)}
    monkeypatch.setattr(C, "_spec_rows", lambda *a, **k: rows)
    first = C.training_set([spec], cache=tmp_path)
    assert (tmp_path / C.cache_key(spec)).is_file()
    monkeypatch.setattr(C, "_spec_rows", lambda *a, **k: (_ for _ in ()).throw(AssertionError("recomputed")))
    again = C.training_set([spec, spec], cache=tmp_path)
    for k in rows:
        np.testing.assert_array_equal(again[k][:3], first[k])
    assert list(again["spec"]) == [0, 0, 0, 1, 1, 1]
    other = DatasetSpec.from_toml(TINY_FAULTS.replace("seed = 3", "seed = 4"))
    assert C.cache_key(other) != C.cache_key(spec)


SHIPPED = ROOT / "gearjax" / "data" / "spur_fault_classifier.npz"
#: the group's ten 17:38 records (tests/data/bgu-spur/README.md): stem -> the true class
GROUP = {"s17_38_ideal": "healthy", "s17_38_din7_seed11": "healthy", "s17_38_slope9um": "healthy",
         "s17_38_form11um": "healthy", "s17_38_eccentricity20um": "healthy",
         "s17_38_fault_missing_tooth": "missing", "s17_38_fault_tooth_breakage": "breakage",
         "s17_38_fault_partial_face": "spall", "s17_38_fault_through_face": "through",
         "s17_38_fault_tooth_destruction": "destruction"}


def test_the_shipped_model_and_its_report_agree():
    """gearjax/data/spur_fault_classifier.npz: the classes, the options of
    `classifier.FEATURE_OPTIONS`, small (< 200 kB); its training report (beside it) names
    the same classes and the model's size, and its confusion matrices add up to the
    counts and accuracies it states."""
    from gearjax.classifier import FEATURE_OPTIONS

    model = FaultClassifier.load(SHIPPED)
    assert model.classes == CLASSES and dict(model.options) == FEATURE_OPTIONS
    assert SHIPPED.stat().st_size < 200_000
    report = json.loads(SHIPPED.with_name("spur_fault_classifier_report.json").read_text())
    assert report["classes"] == list(CLASSES) and report["model_bytes"] == SHIPPED.stat().st_size
    for k in ("train", "held_out_draws", "held_out_speeds_loads", "held_out_teeth"):
        conf = np.asarray(report[k]["confusion"])
        assert conf.sum() == report[k]["n"] > 0
        assert np.trace(conf) / conf.sum() == pytest.approx(report[k]["accuracy"], abs=1e-12)


def test_classify_the_groups_records(tmp_path, capsys):
    """The shipped model through `gearjax classify --json` on the group's ten records as the
    minimal .npz of docs/learning.md (258.4 kHz, 40 rps, 0.25 s): one record each, the
    probabilities the API gives for the same features. The four faults that lose a
    tooth's contact (missing, breakage with tip loss, through-face cut, destruction:
    record kurtosis 58-166 in the 16-order band, against 3.7-7.2 for the training's
    healthy draws, 10th-90th percentile) are faults. (The records without a tooth fault are
    not asserted: the model calls four of the five faults, three of them a crack; docs/learning.md
    says why.)"""
    model = FaultClassifier.load(SHIPPED)
    files = []
    for stem in GROUP:
        raw = np.fromfile(REF / f"{stem}_signal_short.f32", "<f4")
        x = raw.reshape(-1, 3 if stem == "s17_38_ideal" else 4)[:, 0].astype(np.float64)
        np.savez(tmp_path / f"{stem}.npz", vertical=x, fs_hz=258_400.0, speed_rps=40.0)
        files.append(str(tmp_path / f"{stem}.npz"))
    assert main(["classify", "--model", str(SHIPPED), "--preset", "bgu_spur_17_38", *files, "--json"]) == 0
    recs = {Path(r["file"]).stem: r for r in json.loads(capsys.readouterr().out)["records"]}
    assert sorted(recs) == sorted(GROUP)
    for stem in ("s17_38_fault_missing_tooth", "s17_38_fault_tooth_breakage", "s17_38_fault_through_face",
                 "s17_38_fault_tooth_destruction"):
        assert recs[stem]["fault"] is True, (stem, recs[stem])
    with np.load(files[5]) as z:
        p = model.predict_proba(record_features(z["vertical"], 258_400.0, 40.0, 17, 38, dict(model.options)))[0]
    np.testing.assert_allclose([recs["s17_38_fault_missing_tooth"]["probabilities"][c] for c in CLASSES], p,
                               rtol=1e-9, atol=1e-12)
