#!/usr/bin/env bash
# Lints the Python of the tree without changing it: `ruff check` (the rules of
# pyproject.toml's [tool.ruff]) and `ruff format --check` on python tools tests
# benchmarks. Exit status 0 when both are clean, 1 on any finding (a lint
# error or a file ruff would reformat), 2 when ruff itself cannot run.
# `.venv/bin/ruff format python tools tests benchmarks` fixes the formatting,
# `bash tools/format` (ruff check --fix) the fixable lint.
set -uo pipefail
cd "$(dirname "$0")/.."
RUFF=${RUFF:-.venv/bin/ruff}
if ! "$RUFF" --version >/dev/null 2>&1; then
  echo "lint_python: $RUFF not found or not runnable (run \`make setup\`, or set RUFF)" >&2
  exit 2
fi
PATHS=(python tools tests benchmarks)
status=0
"$RUFF" check --no-fix "${PATHS[@]}" || status=1
"$RUFF" format --check "${PATHS[@]}" || status=1
if [ "$status" -ne 0 ]; then
  echo "lint_python: findings above (ruff format / bash tools/format fix most of them)" >&2
fi
exit "$status"
