"""Machine-learning datasets: spec -> chunked runner -> Zarr store -> reader.

- `spec`: `DatasetSpec`, `load_spec` (the TOML grid, validated);
- `axes`: random axes (distributions drawn per sample from (seed, index, key));
- `fault_axis`: the faults axis (fault specs with fixed or random sizes, labels, GMS tables);
- `lanes`: per-sample inputs of a block (grade, fault GMS, zeta, modulation, chain);
- `store`: the Zarr v3 layout, creation, markers with checksums, the manifest, lock, status;
- `runner`: `generate` (chunks in this process or on Dask, resume), chunk repair;
- `reader`: `open_dataset`, `iter_batches`;
- `stream`: `stream`, the spec's batches computed on the fly (no store), bit-identical to the
  store's samples; `gearjax.datasets.torch.StreamDataset` wraps it for PyTorch (needs torch);
- `integrity`: `verify`, the store's files against its manifest and every chunk, and repair.
See docs/datasets.md.
"""
from .integrity import verify
from .reader import iter_batches, open_dataset
from .runner import auto_chunk_size, generate, max_chunk_size, simulate_samples
from .spec import DatasetSpec, load_spec
from .store import store_info
from .stream import stream

__all__ = ["DatasetSpec", "load_spec", "generate", "verify", "open_dataset", "iter_batches", "auto_chunk_size",
           "max_chunk_size", "simulate_samples", "store_info", "stream"]
