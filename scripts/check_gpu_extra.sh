#!/usr/bin/env bash
# The [gpu] extra resolves with every tested Python's constraints file (issue 39): pip's
# resolver in a dry run for the wheels of that Python on this platform (Linux x86_64 in CI);
# nothing is installed (pip downloads the wheels it needs to read, about 2 GB the first time,
# into its cache). Prints the jax, jaxlib and CUDA plugin versions each file resolves to.
#   bash scripts/check_gpu_extra.sh        (PY=python: the interpreter that runs pip; default .venv's)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
mapfile -t reqs < <("$PY" -c 'import tomllib; print("\n".join(tomllib.load(open("pyproject.toml", "rb"))["project"]["optional-dependencies"]["gpu"]))')
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for c in constraints/py*.txt; do
  v=${c#constraints/py}; v=${v%.txt}
  if ! "$PY" -m pip install -q --dry-run --ignore-installed --only-binary=:all: --python-version "$v" \
       --target "$tmp/t$v" --report "$tmp/r$v.json" -c "$c" "${reqs[@]}" > "$tmp/log$v" 2>&1; then
    echo "error: the [gpu] extra (${reqs[*]}) does not resolve with $c:" >&2
    tail -n 5 "$tmp/log$v" >&2
    exit 1
  fi
  "$PY" - "$tmp/r$v.json" "$c" <<'PYEOF'
import json, sys
got = {i["metadata"]["name"].lower(): i["metadata"]["version"] for i in json.load(open(sys.argv[1]))["install"]}
want = ("jax", "jaxlib", "jax-cuda12-plugin", "jax-cuda12-pjrt")
missing = [n for n in want if n not in got]
if missing:
    sys.exit(f"error: the [gpu] extra resolved with {sys.argv[2]} without {', '.join(missing)}")
print(f"[gpu] extra resolves with {sys.argv[2]}: " + ", ".join(f"{n} {got[n]}" for n in want))
PYEOF
done
