"""The classifier study of docs/learning.md ("Training runs so far"): the features of the
training specs (streamed, or read from a feature cache), their 10th / 50th / 90th
percentiles per class, and a sweep of MLP settings scored on a 25 % hold-out and on the
group's ten 17:38 records (studies/group_records_npz.py).

    python studies/classifier_features.py --cache features/ \
        scripts/specs/classifier/spur_modal.toml scripts/specs/classifier/spur_etdrk4.toml
"""
from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

SHOWN = ("record_kurtosis", "gear_fm4", "gear_peak_tooth")


def main() -> None:
    import group_records_npz as G

    from gearjax import classifier as C
    from gearjax.datasets import load_spec

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("specs", nargs="+", type=Path)
    ap.add_argument("--cache", type=Path, help="feature cache folder (training_set(cache=))")
    a = ap.parse_args()
    d = C.training_set([load_spec(p) for p in a.specs], cache=a.cache, log=print)
    X, y, names = d["X"], d["y"], list(d["names"])
    for f in SHOWN:
        j = names.index(f)
        print(f, {C.CLASSES[c]: np.round(np.percentile(X[y == c, j], [10, 50, 90]), 2).tolist() for c in np.unique(y)})
    held = np.random.default_rng(0).random(len(y)) < 0.25
    GX = np.concatenate([C.record_features(G.load(s), G.FS_HZ, G.SPEED_RPS, 17, 38) for s in G.RECORDS])
    truth = [t for _, t in G.RECORDS.values()]
    for width, depth, wd, steps in itertools.product((32, 64), (1, 2), (1e-3, 1e-2, 1e-1), (1000, 3000)):
        m = C.train(X[~held], y[~held], names, width=width, depth=depth, weight_decay=wd, steps=steps)
        acc = float(np.mean(m.predict(X[held]) == y[held]))
        pred = [C.CLASSES[i] for i in m.predict(GX)]
        det = sum((p != "healthy") == (t != "healthy") for p, t in zip(pred, truth))
        typ = sum(p == t for p, t in zip(pred, truth) if t != "healthy")
        print(f"width {width} depth {depth} weight decay {wd:g} steps {steps}: held-out {acc:.3f}; group records: "
              f"fault / no fault {det}/10, type {typ}/5; {pred}", flush=True)


if __name__ == "__main__":
    main()
