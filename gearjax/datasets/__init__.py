"""Machine-learning datasets: spec -> chunked runner -> Zarr store -> reader."""
from ._legacy import *  # noqa: F401,F403
from ._legacy import DatasetSpec, generate, iter_batches, load_spec, open, simulate_samples, store_info  # noqa: F401
