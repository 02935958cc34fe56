"""A PyTorch `IterableDataset` over `gearjax.datasets.stream` (needs torch, which gearjax does
not depend on: `pip install torch`).

    from gearjax.datasets.torch import StreamDataset
    loader = torch.utils.data.DataLoader(StreamDataset(spec, batch_size=64), batch_size=None)

Each item is one batch of the stream as a dict: "signals" a float32 tensor (b, channel,
time), the numeric labels tensors, the string labels (preset, fault_type, fault_wheel)
lists. With DataLoader workers, worker i of n streams the batches i, i + n, ... of the
range, so the samples come once each, in batches identical to the single-process stream's.
"""
from __future__ import annotations

from typing import Optional

try:
    import torch
except ImportError as e:                     # pragma: no cover (tested where torch is absent)
    raise ImportError("gearjax.datasets.torch needs PyTorch: pip install torch") from e

import numpy as np

from .. import _checks
from .spec import DatasetSpec
from .stream import stream

__all__ = ["StreamDataset"]


class StreamDataset(torch.utils.data.IterableDataset):
    """The batches of `stream(spec, batch_size, start, stop, include_invalid)` as tensors."""

    def __init__(self, spec: DatasetSpec, batch_size: int, start: int = 0, stop: Optional[int] = None,
                 include_invalid: bool = False):
        super().__init__()
        stream(spec, batch_size, start, stop, include_invalid)     # validates (a generator: no work yet)
        self.spec, self.batch_size, self.start = spec, int(batch_size), int(start)
        self.stop = spec.n_samples if stop is None else int(stop)
        self.include_invalid = _checks.flag("include_invalid", include_invalid)

    def __iter__(self):
        info = torch.utils.data.get_worker_info()
        i, n = (0, 1) if info is None else (info.id, info.num_workers)
        starts = range(self.start, self.stop, self.batch_size)[i::n]
        for a in starts:
            b = min(self.stop, a + self.batch_size)
            for batch in stream(self.spec, self.batch_size, a, b, self.include_invalid):
                yield {k: torch.from_numpy(v) if isinstance(v, np.ndarray) and v.dtype.kind in "fiub" else
                       ([str(x) for x in v] if isinstance(v, np.ndarray) else v) for k, v in batch.items()}

    def __len__(self):
        return len(range(self.start, self.stop, self.batch_size))
