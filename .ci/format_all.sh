#!/usr/bin/env bash
# Bring the whole tree to the ruff settings of pyproject.toml: the safe lint fixes (import order, pyupgrade,
# unused imports), then the formatter. Run it ONCE, after every open branch has been merged (a whole-tree
# reformat on one branch would make the others' merges impossible), commit the result alone, then let
# .ci/run check it (`ruff check`, `ruff format --check`, `mypy` before the tests).
set -euo pipefail
cd "$(dirname "$0")/.."
command -v ruff >/dev/null 2>&1 || pip install -q "ruff>=0.6"
ruff check --fix --exit-zero --quiet wbc_dmp tests   # safe fixes only; what needs a hand is listed by the check below
ruff format wbc_dmp tests
ruff check --fix --exit-zero --quiet wbc_dmp tests   # the formatter can re-expose an import-order fix
ruff format --check wbc_dmp tests
ruff check wbc_dmp tests              # non-zero if anything is left for a person (e.g. zip() without strict=)
