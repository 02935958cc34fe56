"""`gearjax.datasets.stream`: the spec's batches on the fly, against the store `generate`
writes from the same spec (tests/tiny_spec.py, as test_datasets: one group, the same
compiled programs)."""
import numpy as np
import pytest

import gearjax.datasets as D
from tiny_spec import CHUNK, TINY


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    spec = D.DatasetSpec.from_toml(TINY)
    out = tmp_path_factory.mktemp("stream") / "ref.zarr"
    D.generate(spec, out, chunk_size=CHUNK)
    return spec, out


def _cat(batches):
    keys = batches[0].keys()
    return {k: np.concatenate([b[k] for b in batches]) for k in keys}


def test_stream_is_the_store_bit_for_bit(store):
    """Samples 3..28 in batches of 5 (ending mid-block and mid-chunk, crossing the store's
    chunk boundary at 16, lanes of width 4 cut anywhere): every signal value bit-identical
    to the store's (NaN where invalid), every label equal; without include_invalid the two
    forced-invalid samples (5 and 20) are dropped, as iter_batches drops them."""
    spec, out = store
    got = _cat(list(D.stream(spec, 5, start=3, stop=29, include_invalid=True)))
    ref = _cat(list(D.iter_batches(out, 64, include_invalid=True)))
    sel = np.arange(3, 29)
    assert got["signals"].dtype == np.float32 and got["signals"].shape == ref["signals"][sel].shape
    # bit-identical: the same float32 words (NaNs included)
    assert np.array_equal(got["signals"].view(np.uint32), ref["signals"][sel].view(np.uint32))
    assert set(got) == set(ref)
    for k in ref:
        if k != "signals":
            assert np.array_equal(got[k], ref[k][sel]), k
    assert not got["valid"][[5 - 3, 20 - 3]].any() and got["valid"].sum() == len(sel) - 2
    kept = _cat(list(D.stream(spec, 7, start=3, stop=29)))
    assert np.array_equal(kept["sample"], sel[(sel != 5) & (sel != 20)])
    assert np.array_equal(kept["signals"].view(np.uint32), got["signals"][got["valid"]].view(np.uint32))


@pytest.mark.parametrize("kw,name", [(dict(batch_size=0), "batch_size"), (dict(start=32), "start"),
                                     (dict(start=4, stop=4), "stop"), (dict(stop=33), "stop"),
                                     (dict(include_invalid=1), "include_invalid")])
def test_bad_arguments_named_before_any_work(kw, name):
    spec = D.DatasetSpec.from_toml(TINY)
    args = dict(batch_size=4) | kw
    with pytest.raises(ValueError, match=name):
        D.stream(spec, **args)


def test_torch_adapter():
    """The PyTorch adapter yields the stream's batches as tensors (torch is not a gearjax
    dependency: skipped where it is not installed)."""
    torch = pytest.importorskip("torch", reason="torch is not installed: gearjax.datasets.torch untested here")
    from gearjax.datasets.torch import StreamDataset

    spec = D.DatasetSpec.from_toml(TINY)
    ds = StreamDataset(spec, batch_size=8, start=0, stop=16)
    items = list(ds)
    ref = _cat(list(D.stream(spec, 8, 0, 16)))
    assert len(items) == len(ds) == 2
    sig = torch.cat([b["signals"] for b in items]).numpy()
    assert np.array_equal(sig.view(np.uint32), ref["signals"].view(np.uint32))
