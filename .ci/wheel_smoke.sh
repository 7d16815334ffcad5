#!/usr/bin/env bash
# CI: wbc-dmp as a user installs it into their own environment, away from the checkout.
# Builds the sdist and, from it, the wheel (python -m build); checks both (twine check --strict);
# installs the wheel into a fresh venv in a temporary folder (dependencies from the index); then,
# from another temporary folder, runs wbc-dmp --version, one short closed-loop run, the same run
# with a demonstration file of the user's own, one quick study and the README's "Use it" snippet.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
tmp="$(mktemp -d "${TMPDIR:-/tmp}/wbc-dmp-wheel.XXXXXX")"
trap 'rm -rf "$tmp"' EXIT
unset PYTHONPATH
export PIP_DISABLE_PIP_VERSION_CHECK=1 MPLBACKEND=Agg
start=$SECONDS
step() { echo "wheel smoke [$((SECONDS - start)) s]: $*"; }
quiet() { "$@" >"$tmp/step.log" 2>&1 || { cat "$tmp/step.log"; exit 1; }; }  # output only on failure

step "build sdist and wheel"
python -m venv "$tmp/tools"
quiet "$tmp/tools/bin/pip" install -q build twine
quiet "$tmp/tools/bin/python" -m build --outdir "$tmp/dist" "$root"
"$tmp/tools/bin/twine" check --strict "$tmp/dist"/*

step "install the wheel into a fresh venv"
python -m venv "$tmp/venv"
quiet "$tmp/venv/bin/pip" install -q "$tmp/dist"/wbc_dmp-*.whl
export PATH="$tmp/venv/bin:$PATH"
mkdir "$tmp/elsewhere" && cd "$tmp/elsewhere"
python - "$tmp/venv" <<'PY'
import sys
import wbc_dmp
from wbc_dmp.sim.demos import REACH_CSV
assert wbc_dmp.__file__.startswith(sys.argv[1]), wbc_dmp.__file__
assert "/wbc_dmp/_data/models/" in str(REACH_CSV), REACH_CSV
# the compiled modules came with the wheel (the CI machine has a compiler) and are in use
import wbc_dmp.dmp._goal  # noqa: E401
import wbc_dmp.dmp.core
from wbc_dmp import _compiled
assert _compiled.is_compiled(wbc_dmp.dmp.core), wbc_dmp.dmp.core.__file__  # the DMP step, compiled
from wbc_dmp.control import tsid
from wbc_dmp.dmp import compiled
from wbc_dmp.robot import plant
assert tsid.ACCELERATED and compiled.ACCELERATED and plant.ACCELERATED, (tsid.ACCELERATED, compiled.ACCELERATED)
assert compiled.goal_kernels() is not None
from wbc_dmp._compiled import is_compiled, load
assert is_compiled(load("wbc_dmp.sim.loop_command"))
PY

step "wbc-dmp --version"
version="$(python -c 'import wbc_dmp; print(wbc_dmp.__version__)')"
test "$(wbc-dmp --version)" = "wbc-dmp $version"

step "wbc-dmp run E-3 --rate 125"
wbc-dmp run E-3 --rate 125 --csv run.csv | tee run.txt
python -c 'import csv, sys; r = next(csv.DictReader(open("run.csv"))); sys.exit(r["limit_violations"] != "0")'

step "wbc-dmp run E-3 --rate 125 --demo own.csv"
python -c 'from wbc_dmp.sim.demos import load_demo, save_demo; t, Y = load_demo(); save_demo("own.csv", t, Y + [0, 0.05, 0])'
wbc-dmp run E-3 --rate 125 --demo own.csv --csv run_own.csv >run_own.txt
python -c 'import csv, sys; r = next(csv.DictReader(open("run_own.csv"))); sys.exit(r["limit_violations"] != "0")'
status=0; wbc-dmp run E-3 --demo missing.csv 2>err.txt || status=$?
test "$status" = 2 && grep -q "error: --demo: path: no demonstration file at missing.csv" err.txt

step "wbc-dmp run E-3 --rate 125 --fault qp-fail:50 --fault dmp-nan:20"
wbc-dmp run E-3 --rate 125 --fault qp-fail:50 --fault dmp-nan:20 >run_fault.txt
grep -q "independent check: 0 limit violations, 0 non-finite" run_fault.txt

step "wbc-dmp study robustness --episodes 4 --workers 1 (Dask LocalCluster)"
wbc-dmp study robustness --episodes 4 --workers 1 --no-progress --out results
python -c 'import json, sys; s = json.load(open("results/robustness/summary.json")); sys.exit(s["limit_violations"] + s["nonfinite"] + s["exceptions"] != 0 or s["episodes"] != 4)'

step "wbc-dmp study canonical --quick"
wbc-dmp study canonical --quick --no-progress --out results
test -s results/REPORT.md

step "the README's Use it snippet"
python - "$root/README.md" >snippet.py <<'PY'
import re, sys
text = open(sys.argv[1], encoding="utf-8").read()
found = re.search(r"^## Use it\n.*?^```python\n(.*?)^```", text, re.S | re.M)
sys.exit("README.md: no python block under '## Use it'") if found is None else print(found.group(1))
PY
python snippet.py

step "passed"
