"""The short dataset spec of tests/test_datasets.py and tests/test_store_integrity.py: one
spec (and chunk size 16 for their reference stores), so the two modules, run in one process,
simulate with the same compiled programs."""

# A short version of scripts/specs/small.toml (same grid shape, 0.05 s signals): 32 samples.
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

CHUNK = 16           # the reference store's chunk size (two chunks)
