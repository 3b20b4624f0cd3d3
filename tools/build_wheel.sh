#!/usr/bin/env bash
# The portable wheel (`make wheel`): retherm's wheel built by scikit-build-core with the project's venv
# (no build isolation, offline; the CMake build directory build/<wheel tag> of pyproject.toml is reused),
# then `auditwheel repair` to a manylinux tag, written to dist/ (or --out DIR):
#   dist/retherm-<version>-cp311-cp311-manylinux_2_34_x86_64.whl
#
# What the wheel's ELF files (retherm/_core*.so, retherm/bin/retherm-engine, retherm/bin/retherm-plant) need:
# - liblcm: nothing at run time. The apps contain the lcm 1.5.3 wheel's static liblcm.a (CMakeLists.txt,
#   RETHERM_LCM_STATIC, the default in a wheel build), _core does not use LCM: no liblcm.so is NEEDED, so
#   neither the lcm wheel's nor Debian's liblcm 1.3.1 is ever looked up (nothing to --exclude or graft).
# - toml++: nothing, it is compiled in (header-only, CMakeLists.txt).
# - libglib-2.0.so.0 (liblcm's): from the system. It is on every manylinux policy's list of libraries a
#   distribution provides, so auditwheel does not graft it (the lcm wheel's own _lcm.so loads the
#   system's too).
# - glibc, libstdc++, libgcc_s, libm: the policy's; their symbol versions decide the tag.
# Anything else that a change adds is grafted by auditwheel into retherm.libs/.
#
# --plat is the floor the README promises (glibc >= 2.34): a wheel that needs newer symbols fails here;
# auditwheel still tags a more compatible policy if the wheel meets one.
#
#   bash tools/build_wheel.sh [--out DIR] [--wheel FILE]
# --wheel FILE: repair that wheel (e.g. the one `pip install .` built in its isolated environment:
# tests/python/test_wheel_install.py) instead of building one.
# Environment: PYTHON (default .venv/bin/python), RETHERM_WHEEL_PLAT (default manylinux_2_34_x86_64),
# CMAKE_BUILD_PARALLEL_LEVEL (the compile jobs).
# Prints the repaired wheel's path as its last line.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
PLAT=${RETHERM_WHEEL_PLAT:-manylinux_2_34_x86_64}
OUT=dist
WHEEL=
while [ $# -gt 0 ]; do
  case $1 in
    --out) OUT=$2; shift 2 ;;
    --wheel) WHEEL=$2; shift 2 ;;
    *) echo "usage: $0 [--out DIR] [--wheel FILE]" >&2; exit 2 ;;
  esac
done
[ -x "$PY" ] || { echo "build_wheel: no $PY (run make setup)" >&2; exit 1; }
# auditwheel runs patchelf from PATH: the PyPI packages of requirements.txt, in the venv's bin/
PATH="$(cd "$(dirname "$PY")" && pwd):$PATH"
export PATH
"$PY" -m auditwheel --version > /dev/null 2>&1 || { echo "build_wheel: auditwheel missing in $PY (make setup)" >&2; exit 1; }
command -v patchelf > /dev/null || { echo "build_wheel: patchelf missing beside $PY (make setup)" >&2; exit 1; }

raw=$(mktemp -d)
trap 'rm -rf "$raw"' EXIT
mkdir -p build "$OUT"
if [ -n "$WHEEL" ]; then
  whl=$WHEEL
  echo "build_wheel: repairing $(basename "$whl"), $(stat -c %s "$whl") bytes"
else
  # one build at a time in the build directory (the lock tests/python/test_wheel_install.py takes too);
  # the checkout's PYTHONPATH (python/, build/python) must not leak into the wheel's build
  env -u PYTHONPATH flock build/wheel-build.lock \
    "$PY" -m pip wheel --no-deps --no-build-isolation --disable-pip-version-check -w "$raw" .
  whl=$(ls "$raw"/retherm-*.whl)
  echo "build_wheel: built $(basename "$whl"), $(stat -c %s "$whl") bytes"
fi
"$PY" -m auditwheel show "$whl"
"$PY" -m auditwheel repair --plat "$PLAT" -w "$raw/repaired" "$whl"
fixed=$(ls "$raw"/repaired/retherm-*.whl)
case $(basename "$fixed") in
  *-manylinux_*.whl) ;;
  *) echo "build_wheel: auditwheel gave $(basename "$fixed"), not a manylinux wheel" >&2; exit 1 ;;
esac
mv -f "$fixed" "$OUT/"
fixed="$OUT/$(basename "$fixed")"
echo "build_wheel: repaired $(basename "$fixed"), $(stat -c %s "$fixed") bytes"
echo "$(cd "$(dirname "$fixed")" && pwd)/$(basename "$fixed")"
