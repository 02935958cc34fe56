#!/usr/bin/env bash
# Wheel check: build gearjax's wheel from a clean copy of the working tree, install it ALONE into an
# empty venv (with constraints/pyX.Y.txt of that Python), and run it from a directory outside the
# source tree: import, --version, `demo --fast`, `simulate --params <installed data>/phm09_fit.json`,
# `classify --model <installed data>/spur_fault_classifier.npz` on the group's missing-tooth record.
#
#   bash scripts/check_wheel.sh            # Python: $PY, else python3.11 / 3.12 / 3.13 / python3 (>= 3.11)
#   PY=python3.13 bash scripts/check_wheel.sh
#   KEEP=1 bash scripts/check_wheel.sh     # keep the work directory (printed) for a look
#
# Exits non-zero on any failure; the last line is a one-line summary.
set -uo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
WORK=$(mktemp -d "${TMPDIR:-/tmp}/gearjax-wheel.XXXXXX")
if [ "${KEEP:-0}" = 1 ]; then echo "work directory: $WORK"; else trap 'rm -rf "$WORK"' EXIT; fi
T0=$SECONDS

fatal() { echo "check_wheel: FAILED at $1 ($((SECONDS - T0)) s)"; exit 1; }

find_py() {  # find_py X.Y -> a command running Python X.Y (PATH, system, pyenv versions)
  local c
  for c in "python$1" "/usr/bin/python$1" "/usr/local/bin/python$1" \
           $(ls -d "${PYENV_ROOT:-$HOME/.pyenv}/versions/$1".*/bin/python"$1" 2>/dev/null | sort -V | tail -n 1); do
    [ "$("$c" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)" = "$1" ] && { echo "$c"; return 0; }
  done
  return 1
}
if [ -z "${PY:-}" ]; then
  PY=$(find_py 3.11 || find_py 3.12 || find_py 3.13 ||
       { python3 -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null && echo python3; }) ||
    { echo "check_wheel: FAILED: no Python >= 3.11 found (set PY=...)"; exit 1; }
fi
PYVER=$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])') || fatal "running $PY"
CONSTRAINTS="$ROOT/constraints/py$PYVER.txt"
if [ -f "$CONSTRAINTS" ]; then CFLAG=(-c "$CONSTRAINTS"); else
  CFLAG=(); echo "note: no constraints/py$PYVER.txt (Python $PYVER is untested): newest versions"; fi
echo "== Python $PYVER ($PY), constraints: ${CFLAG[*]:-none}"
export PIP_DISABLE_PIP_VERSION_CHECK=1
unset PYTHONPATH

# ---- 1. a clean copy of the tree (tracked + untracked-not-ignored files: no stale build/, no .venv)
mkdir -p "$WORK/src"
if git -C "$ROOT" rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  (cd "$ROOT" && git ls-files -z -co --exclude-standard |
     while IFS= read -r -d '' f; do [ -f "$f" ] && printf '%s\0' "$f"; done |
     tar --null -T - -cf - | tar -C "$WORK/src" -xf -) || fatal "copying the source tree"
else
  (cd "$ROOT" && tar --exclude='./.venv*' --exclude=./build --exclude=./out --exclude='*.egg-info' -cf - .) |
    tar -C "$WORK/src" -xf - || fatal "copying the source tree"
fi

# ---- 2. build the wheel (in its own venv with `build`; the backend in build's isolated env)
echo "== building the wheel"
"$PY" -m venv "$WORK/build-venv" || fatal "creating the build venv"
"$WORK/build-venv/bin/pip" install -q "${CFLAG[@]}" build || fatal "installing build"
"$WORK/build-venv/bin/python" -m build --wheel --outdir "$WORK/dist" "$WORK/src" >"$WORK/build.log" 2>&1 ||
  { tail -n 30 "$WORK/build.log"; fatal "python -m build --wheel"; }
WHEEL=$(ls "$WORK"/dist/gearjax-*.whl 2>/dev/null | head -n 1)
[ -n "$WHEEL" ] || fatal "finding the built wheel"
echo "   $(basename "$WHEEL")"

# ---- 3. an empty venv with the wheel alone
echo "== installing the wheel into an empty venv"
"$PY" -m venv "$WORK/venv" || fatal "creating the venv"
V="$WORK/venv/bin"
"$V/pip" install -q --upgrade pip >/dev/null 2>&1
"$V/pip" install -q "${CFLAG[@]}" "$WHEEL" >"$WORK/install.log" 2>&1 ||
  { tail -n 30 "$WORK/install.log"; fatal "pip install of the wheel"; }

# ---- 4. checks, each run from a directory outside the source tree
mkdir -p "$WORK/run"; cd "$WORK/run" || fatal "cd"
PASSED=(); FAILED=()
check() {  # check NAME COMMAND...: runs it, output in $WORK/NAME.out
  local name=$1; shift
  local log="$WORK/${name// /_}.out" t=$SECONDS
  if "$@" >"$log" 2>&1; then PASSED+=("$name"); echo "PASS  $name ($((SECONDS - t)) s)"
  else FAILED+=("$name"); echo "FAIL  $name ($((SECONDS - t)) s):"; tail -n 15 "$log" | sed 's/^/      /'; fi
}

check "wheel holds data" "$V/python" - "$WHEEL" <<'EOF'
import sys, zipfile
names = zipfile.ZipFile(sys.argv[1]).namelist()
need = ["gearjax/data/phm09_fit.json", "gearjax/data/phm09_measured.csv", "gearjax/data/spur_fault_classifier.npz",
        "gearjax/data/spur_fault_classifier_report.json", "gearjax/__main__.py", "gearjax/cli/app.py",
        "gearjax/reference/__init__.py", "gearjax/reference/__main__.py"]
missing = [n for n in need if n not in names]
assert not missing, f"missing from the wheel: {missing}"
assert not [n for n in names if n.startswith(("tests/", "scripts/", "notebooks/", "benchmarks/", "studies/"))], "wheel carries non-package files"
print(len(names), "files")
EOF
check "import gearjax" "$V/python" -c '
import importlib.metadata as md, pathlib, sys, gearjax
f = pathlib.Path(gearjax.__file__).resolve()
print(gearjax.__version__, f)
assert pathlib.Path(sys.prefix).resolve() in f.parents, f"gearjax imported from outside the venv: {f}"
assert gearjax.__version__ == md.version("gearjax"), (gearjax.__version__, md.version("gearjax"))
'
VERSION=$("$V/python" -c 'import importlib.metadata as md; print(md.version("gearjax"))' 2>/dev/null)
check "gearjax --version" bash -c '"$1/gearjax" --version | tee /dev/stderr | grep -qF -- "$2"' _ "$V" "${VERSION:-?}"
check "gearjax demo --fast" bash -c '"$1/gearjax" demo --fast --out "$2" && ls "$2" && ls "$2" | grep -q "\.png$"' \
  _ "$V" "$WORK/demo"
DATA=$("$V/python" -c 'import gearjax, pathlib; print(pathlib.Path(gearjax.__file__).parent / "data")' 2>/dev/null)
check "gearjax simulate --params" bash -c '"$1/gearjax" simulate --params "$2/phm09_fit.json" --preset phm09_helical \
  --speed-rps 40 --load-label High --json > "$3" && "$1/python" -c "import json, sys; print(json.load(open(sys.argv[1])))" "$3"' \
  _ "$V" "$DATA" "$WORK/simulate.json"
# the shipped classifier on one of the group's records (the source tree's tests/data: not in the wheel),
# written as the minimal .npz of docs/learning.md; the missing tooth must be called a fault
check "gearjax classify" bash -c '"$1/python" -c "
import numpy as np, sys
x = np.fromfile(sys.argv[1], \"<f4\").reshape(-1, 4)[:, 0]
np.savez(sys.argv[2], vertical=x.astype(np.float64), fs_hz=258400.0, speed_rps=40.0)
" "$2/tests/data/bgu-spur/s17_38_fault_missing_tooth_signal_short.f32" "$3/missing.npz" &&
  "$1/gearjax" classify --model "$4/spur_fault_classifier.npz" --preset bgu_spur_17_38 "$3/missing.npz" --json > "$3/classify.json" &&
  "$1/python" -c "
import json, sys
r = json.load(open(sys.argv[1]))[\"records\"]
print(r)
assert len(r) == 1 and r[0][\"fault\"] is True, r
" "$3/classify.json"' _ "$V" "$ROOT" "$WORK" "$DATA"

N=$(( ${#PASSED[@]} + ${#FAILED[@]} ))
if [ ${#FAILED[@]} -eq 0 ]; then
  echo "check_wheel: OK, ${#PASSED[@]}/$N checks passed (Python $PYVER, $(basename "$WHEEL"), $((SECONDS - T0)) s)"
else
  echo "check_wheel: FAILED, ${#PASSED[@]}/$N checks passed; failed: $(IFS=,; echo "${FAILED[*]}" | sed 's/,/, /g') (Python $PYVER, $((SECONDS - T0)) s)"
  exit 1
fi
