#!/usr/bin/env bash
# Create the benchmark-only environment .venv-bench with a peer identification
# package (pysib from PyPI), so the main .venv stays clean.
#   bash benchmarks/setup_bench_env.sh            # creates /path/to/repo/.venv-bench
# The benchmark (benchmarks/bench_sysid.py) runs retherm in .venv and the peer
# in .venv-bench, in a subprocess.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${1:-$ROOT/.venv-bench}"
PY="${PYTHON:-python3.11}"
command -v "$PY" >/dev/null || PY=python3
if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install --quiet --upgrade pip
"$VENV/bin/python" -m pip install --quiet "numpy>=1.26" "scipy>=1.11" "pysib==0.2.5"
"$VENV/bin/python" -c "import pysib, numpy; print('pysib', getattr(pysib, '__version__', '0.2.5'), 'numpy', numpy.__version__, 'ok')"
