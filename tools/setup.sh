#!/usr/bin/env bash
# Installs what retherm needs on a Debian 12 machine, doing only what is
# missing: Debian packages (as root, via apt-get), the project's virtual
# environment .venv with the pinned Python packages, and a .pth file that puts
# python/ and build/python/ on the venv's path for this checkout.
# Idempotent and quick when nothing changed. Used by `make setup`.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
VENV=${VENV:-.venv}
STAMPS=.stamps
mkdir -p "$STAMPS"

# Debian packages for what PyPI does not carry well (see README: Dependencies).
DEB_PACKAGES=(g++ make cmake ninja-build pkg-config libeigen3-dev libgtest-dev libgmock-dev
              libtomlplusplus-dev libcli11-dev libglib2.0-0
              rt-tests     # cyclictest, the kernel's own latency figure for benchmarks/bench_loop_timing.py
              clang libclang-rt-14-dev   # libFuzzer and the sanitizer runtimes of `make fuzz`
              clang-format               # the C++ style (.clang-format): tools/check_cpp_format.sh, make format
              chromium chromium-driver)  # the console's browser test (Selenium drives headless Chromium; Playwright
                                         # would download a browser of its own, which this project does not)

missing=()
for p in "${DEB_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
# The interpreter needs venv with ensurepip (Debian: python3-venv) and its C
# headers (python3-dev, for pybind11). Try a throw-away venv to know.
if [ ! -x "$VENV/bin/python" ]; then
  probe=$(mktemp -d)
  if ! "$PYTHON" -m venv "$probe/v" >/dev/null 2>&1; then missing+=(python3-venv); fi
  rm -rf "$probe"
fi
if ! "$PYTHON" -c "import sysconfig, os, sys; sys.exit(0 if os.path.exists(os.path.join(sysconfig.get_paths()['include'], 'Python.h')) else 1)"; then
  missing+=(python3-dev)
fi
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${missing[*]}"
  if [ "$(id -u)" -ne 0 ]; then
    echo "setup: need root to install ${missing[*]} (run as root, or install them and re-run)" >&2
    exit 1
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

if [ ! -x "$VENV/bin/python" ]; then
  echo "setup: creating $VENV"
  "$PYTHON" -m venv "$VENV"
fi
req_hash=$(sha256sum requirements.txt | cut -c1-16)
if [ ! -f "$STAMPS/requirements.$req_hash" ]; then
  echo "setup: installing Python packages (requirements.txt)"
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check --upgrade pip
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r requirements.txt
  rm -f "$STAMPS"/requirements.*
  touch "$STAMPS/requirements.$req_hash"
fi

site=$("$VENV/bin/python" -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")
pth="$site/retherm-dev.pth"
want=$(printf '%s\n%s\n' "$PWD/python" "$PWD/build/python")
if [ ! -f "$pth" ] || [ "$(cat "$pth")" != "$want" ]; then
  printf '%s\n' "$want" > "$pth"
fi
