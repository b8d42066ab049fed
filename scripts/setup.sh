#!/usr/bin/env bash
# Installs what the build and the tests need on a fresh Debian machine, then builds.
# Idempotent: re-running skips what is already there.
#
#   bash scripts/setup.sh        everything: the FMU runtime, the CLI (plots), the Python venv
#   bash scripts/setup.sh fmu    only the FMU runtime (libloli_fmu.so): libclang for bindgen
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
fi
if [ ${#need_apt[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}"
fi

if [ "$mode" = fmu ]; then
  cargo build --release --quiet -p loli-fmu
  exit 0
fi

if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c "import fmpy, numpy, pytest, matplotlib, libcosimpy" 2>/dev/null; then
  python3 -m venv .venv
  .venv/bin/pip install -q --disable-pip-version-check -r requirements.txt
fi

cargo build --release --quiet
