# gearjax — set-up and main commands. Every target that runs code creates .venv and installs on a
# fresh machine: `pip install -c constraints/pyX.Y.txt -e '.[test]'`, X.Y being the venv's Python
# (docs/install.md). PY picks the interpreter of .venv: override with `make test PY=python3.12`.
SHELL := /bin/bash
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PYTHONS ?= 3.11 3.12 3.13
# pytest arguments of test-all-pythons (default: the whole suite, as `make test`)
PYTEST_ARGS ?=
# test-all-pythons makes $(VENV_PREFIX)X.Y for each Python
VENV_PREFIX ?= .venv-

# Shell function: `find_py X.Y` prints a command that runs Python X.Y (PATH, then the system's,
# then pyenv's versions, whose shims on PATH only answer for the pyenv-selected versions).
FIND_PY_SH = find_py() { for c in "python$$1" "/usr/bin/python$$1" "/usr/local/bin/python$$1" $$(ls -d "$${PYENV_ROOT:-$$HOME/.pyenv}/versions/$$1".*/bin/python$$1 2>/dev/null | sort -V | tail -n 1); do [ "$$("$$c" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)" = "$$1" ] && { echo "$$c"; return 0; }; done; return 1; }
# Default interpreter: python3.11, else 3.12, else 3.13, else python3 if it is >= 3.11.
PY ?= $(shell $(FIND_PY_SH); find_py 3.11 || find_py 3.12 || find_py 3.13 || { python3 -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null && echo python3; })

# `pip install` of venv $(1) with constraints/pyX.Y.txt of its Python (none for an untested Python)
define INSTALL_SH
v=$$($(1)/bin/python -c 'import sys; print("%d.%d" % sys.version_info[:2])'); \
c=constraints/py$$v.txt; \
if [ -f "$$c" ]; then cflag="-c $$c"; else cflag=""; echo "note: no $$c (Python $$v is untested): installing the newest versions"; fi; \
$(1)/bin/pip install -q --upgrade pip && \
$(1)/bin/pip install -q $$cflag -e '.[test]'
endef

.PHONY: demo test test-all test-profile test-all-pythons check-wheel check-gpu-extra bench-gpu constraints bench dataset reproduce calibrate clean

$(STAMP): pyproject.toml $(wildcard constraints/py*.txt)
	@if [ ! -x $(BIN)/python ]; then \
	  [ -n "$(PY)" ] || { echo "error: no Python >= 3.11 found (set PY=...)" >&2; exit 1; }; \
	  echo "creating $(VENV) with $(PY)"; $(PY) -m venv $(VENV); \
	fi
	@$(call INSTALL_SH,$(VENV))
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m gearjax demo --out out

# The suite runs in pytest-xdist worker processes: whole test files per worker (a file's module
# fixtures are built once), each notebook on its own (tests/conftest.py's groups). Workers: the
# cores + 1 up to 4 cores (the tests wait on subprocesses and kernels; on 2 cores 3 workers took
# 18.4 min, 2 took 19.7), else the cores. Each process keeps the programs it compiled for the
# modules it runs next (no jax.clear_caches: 3.7-5.6 GB per worker at its peak; one process over
# the whole suite was once seen to segfault inside XLA's compiler after 22 min).
# PYTEST_WORKERS=0 runs it in this process.
PYTEST_WORKERS ?= $(shell n=$$(nproc 2>/dev/null || echo 2); echo $$(( n < 4 ? n + 1 : n )))
test: $(STAMP)
	$(BIN)/python -m pytest -n $(PYTEST_WORKERS) --dist loadgroup -m "not end_to_end" --durations=25

# Everything `make test` runs plus the end-to-end items (marker end_to_end: the notebooks in
# their kernels, the dataset kill/resume across processes), in one run; what .ci/run runs.
test-all: $(STAMP)
	$(BIN)/python -m pytest -n $(PYTEST_WORKERS) --dist loadgroup --durations=25

# The suite as `make test` runs it, with the per-test timing report (tests/timing_plugin.py): wall,
# CPU (with children) and JAX compile time per test, the slowest GEARJAX_TIMING_TOP and per module.
PROFILE_REPORT ?= .pytest_cache/timing.json
test-profile: $(STAMP)
	$(BIN)/python -m pytest -n $(PYTEST_WORKERS) --dist loadgroup -m "not end_to_end" --timing-report=$(PROFILE_REPORT)

# For each of $(PYTHONS) found: a fresh $(VENV_PREFIX)X.Y, its constraints, pytest; then each summary line.
test-all-pythons:
	@$(FIND_PY_SH); status=0; summary=""; \
	for v in $(PYTHONS); do \
	  py=$$(find_py $$v) || { summary+="Python $$v: not found (skipped)"$$'\n'; continue; }; \
	  venv=$(VENV_PREFIX)$$v; echo "=== Python $$v ($$py) -> $$venv"; \
	  rm -rf "$$venv" && $$py -m venv "$$venv" && { $(call INSTALL_SH,$$venv); } \
	    || { summary+="Python $$v: install failed"$$'\n'; status=1; continue; }; \
	  "$$venv/bin/python" -m pytest $(PYTEST_ARGS) 2>&1 | tee "$$venv/pytest.log"; rc=$${PIPESTATUS[0]}; \
	  [ $$rc -eq 0 ] || status=1; \
	  line=$$(grep -E '[0-9]+ (passed|failed|errors?|skipped|deselected|xfailed|xpassed)|no tests ran' "$$venv/pytest.log" | tail -n 1); \
	  [ -n "$$line" ] || line=$$(grep -v '^\s*$$' "$$venv/pytest.log" | tail -n 1); \
	  summary+="Python $$v: $$(echo "$$line" | sed 's/^=* *//; s/ *=*$$//') (exit $$rc)"$$'\n'; \
	done; \
	echo; echo "=== summary"; printf '%s' "$$summary"; exit $$status

# Build the wheel, install it alone in an empty venv, run it from outside the source tree.
check-wheel:
	PY="$(PY)" bash scripts/check_wheel.sh

# The throughput bench on the device JAX picks (a GPU with the [gpu] extra), batches 1024-16384, float64
# and float32, one JSON: benchmarks/bench_gpu.py (BENCH_GPU_ARGS, e.g. --batches 256,1024)
BENCH_GPU_ARGS ?=
bench-gpu: $(STAMP)
	$(BIN)/python benchmarks/bench_gpu.py --out out/bench_gpu.json $(BENCH_GPU_ARGS)

# The [gpu] extra resolves with each constraints/pyX.Y.txt (dry run: nothing installed; .ci/run runs it)
check-gpu-extra: $(STAMP)
	PY=$(BIN)/python bash scripts/check_gpu_extra.sh

# Re-resolve constraints/pyX.Y.txt for LOCK_PYTHONS with the newest versions within pyproject's
# ranges; then run test-all-pythons and commit them. 3.11 is left out by default: its file keeps
# the versions the lower bounds were proven with.
LOCK_PYTHONS ?= 3.12 3.13
constraints:
	@$(FIND_PY_SH); \
	for v in $(LOCK_PYTHONS); do \
	  py=$$(find_py $$v) || { echo "Python $$v: not found (skipped)"; continue; }; \
	  d=$$(mktemp -d); $$py -m venv "$$d/venv" && "$$d/venv/bin/pip" install -q --upgrade pip \
	    && "$$d/venv/bin/pip" install -q -e '.[test]' || exit 1; \
	  { echo "# Python $$v: pip freeze of a fresh venv after \`pip install -e '.[test]'\` (the newest versions the registry"; \
	    echo "# served for Python $$v within pyproject.toml's ranges), $$(date -u +%F). Regenerate: make constraints LOCK_PYTHONS=$$v"; \
	    "$$d/venv/bin/pip" freeze --exclude-editable | grep -iv '^gearjax'; } > constraints/py$$v.txt; \
	  rm -rf "$$d"; echo "wrote constraints/py$$v.txt"; \
	done

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_gms.py
	$(BIN)/python benchmarks/bench_errors.py
	$(BIN)/python benchmarks/bench_simulate.py
	$(BIN)/python benchmarks/bench_dataset.py

dataset: $(STAMP)
	$(BIN)/python -m gearjax dataset --spec scripts/specs/small.toml --out out/small.zarr

reproduce: $(STAMP)
	$(BIN)/python studies/reproduce_paper.py --out out/figures

calibrate: $(STAMP)
	$(BIN)/python studies/calibrate_phm09.py

clean:
	rm -rf out .pytest_cache dist
