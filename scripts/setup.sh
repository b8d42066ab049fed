#!/usr/bin/env bash
# Installs what the build and the tests need on a fresh Debian machine, then builds.
# Idempotent: re-running skips what is already there.
#
#   bash scripts/setup.sh        everything: the FMU runtime for linux64 (glibc 2.17) and win64,
#                                the CLI (plots), the Python venv, the licences, and the test
#                                tools (Wine for the win64 test, Chromium for the model card)
#   bash scripts/setup.sh fmu    only the host FMU runtime (libloli_fmu.so): libclang for bindgen
set -euo pipefail
cd "$(dirname "$0")/.."
mode=${1:-all}

need_apt=()
dpkg -s libclang-dev >/dev/null 2>&1 || need_apt+=(libclang-dev)             # bindgen (fmi-sys)
if [ "$mode" != fmu ]; then
  dpkg -s libfontconfig1-dev >/dev/null 2>&1 || need_apt+=(libfontconfig1-dev) # plotters' text
  dpkg -s libfreetype-dev >/dev/null 2>&1 || need_apt+=(libfreetype-dev)
  dpkg -s fonts-dejavu-core >/dev/null 2>&1 || need_apt+=(fonts-dejavu-core)
  command -v nm >/dev/null 2>&1 || need_apt+=(binutils)                         # the export test
  dpkg -s python3-venv >/dev/null 2>&1 || python3 -m venv --help >/dev/null 2>&1 || need_apt+=(python3-venv)
  command -v x86_64-w64-mingw32-gcc >/dev/null 2>&1 || need_apt+=(gcc-mingw-w64-x86-64) # the win64 DLL
  command -v wine >/dev/null 2>&1 || need_apt+=(wine64 wine)                            # its test
  command -v chromium >/dev/null 2>&1 || need_apt+=(chromium)                           # the model-card test
fi
if [ ${#need_apt[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  # The platform and test tools are optional: without them the tests that need them say so
  # and skip. The build tools are not.
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" ||
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq \
      $(printf '%s\n' "${need_apt[@]}" | grep -vxE 'gcc-mingw-w64-x86-64|wine64|wine|chromium')
fi

if [ "$mode" = fmu ]; then
  cargo build --release --quiet -p loli-fmu
  exit 0
fi

if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c "import fmpy, numpy, pytest, matplotlib, libcosimpy, ziglang, fmu_manipulation_toolbox" 2>/dev/null; then
  python3 -m venv .venv
  .venv/bin/pip install -q --disable-pip-version-check -r requirements.txt
fi

cargo build --release --quiet
# The other platforms (after the host build: `loli pack` takes a cross build older than the
# host build for stale), then the licences that travel in the FMUs.
bash scripts/build-platforms.sh
bash scripts/licenses.sh >/dev/null
# A third master for the tests: the Rust fmi-sim (co-simulation and Model Exchange).
export PATH="$HOME/.cargo/bin:$PATH"
command -v fmi-sim >/dev/null 2>&1 || cargo install --locked --quiet fmi-sim --version 0.7.0 ||
  echo "setup: fmi-sim does not build here; its test skips"
