#!/usr/bin/env bash
# Installs what one command needs on a fresh Debian machine, then builds. Idempotent:
# re-running skips what is already there. Each level adds to the one before:
#
#   bash scripts/setup.sh fmu    the host FMU runtime alone (libloli_fmu.so): libclang for bindgen
#   bash scripts/setup.sh        the main job (scripts/main.sh): fonts for the plots, the Python venv
#                                with fmpy, numpy and matplotlib (requirements.txt), the release
#                                build, and the linux64 and aarch64-linux (glibc 2.17, zig and
#                                cargo-zigbuild from their wheels), win64 (mingw-w64) and macOS
#                                (lld-14, llvm-14) FMU binaries
#   bash scripts/setup.sh test   the tests (scripts/test.sh): pytest and the other masters
#                                (requirements-test.txt: libcosim, fmutool), Wine for the win64
#                                test, QEMU for the aarch64 one, Chromium for the model card, the
#                                Rust fmi-sim
set -euo pipefail
cd "$(dirname "$0")/.."
mode=${1:-main}
case "$mode" in fmu | main | test) ;; *) echo "setup: unknown level '$mode' (fmu, main or test)" >&2; exit 2 ;; esac
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"

need_apt=() optional_apt=() test_apt=()
dpkg -s libclang-dev >/dev/null 2>&1 || need_apt+=(libclang-dev)                 # bindgen (fmi-sys)
if [ "$mode" != fmu ]; then
  dpkg -s libfontconfig1-dev >/dev/null 2>&1 || need_apt+=(libfontconfig1-dev)   # plotters' text
  dpkg -s libfreetype-dev >/dev/null 2>&1 || need_apt+=(libfreetype-dev)
  dpkg -s fonts-dejavu-core >/dev/null 2>&1 || need_apt+=(fonts-dejavu-core)
  python3 -m venv --help >/dev/null 2>&1 || need_apt+=(python3-venv)
  command -v x86_64-w64-mingw32-gcc >/dev/null 2>&1 || optional_apt+=(gcc-mingw-w64-x86-64) # the win64 DLL
  command -v ld64.lld-14 >/dev/null 2>&1 || optional_apt+=(lld-14)                 # the macOS dylibs
  command -v llvm-lipo-14 >/dev/null 2>&1 || optional_apt+=(llvm-14)               # their universal dylib, llvm-nm
fi
if [ "$mode" = test ]; then
  command -v nm >/dev/null 2>&1 || need_apt+=(binutils)                           # the export test
  command -v wine >/dev/null 2>&1 || test_apt+=(wine64 wine)                      # the win64 test
  command -v chromium >/dev/null 2>&1 || test_apt+=(chromium)                     # the model-card test
  command -v qemu-aarch64 >/dev/null 2>&1 || test_apt+=(qemu-user)                # the aarch64-linux test
  [ -e /usr/aarch64-linux-gnu/lib/ld-linux-aarch64.so.1 ] || test_apt+=(libc6-arm64-cross)
fi
if [ $((${#need_apt[@]} + ${#optional_apt[@]} + ${#test_apt[@]})) -gt 0 ]; then
  $SUDO apt-get update -qq
  export DEBIAN_FRONTEND=noninteractive
  # The build tools must install; the platform and test tools may fail, and the tests that
  # need them then say so and skip. The build tools come without their recommendations; Wine
  # and Chromium with theirs (fonts and libraries a real window draws with).
  [ ${#need_apt[@]} -eq 0 ] || $SUDO apt-get install -y -qq --no-install-recommends "${need_apt[@]}" >/dev/null
  [ ${#optional_apt[@]} -eq 0 ] || $SUDO apt-get install -y -qq --no-install-recommends "${optional_apt[@]}" >/dev/null ||
    echo "setup: cannot install ${optional_apt[*]}; no win64 or macOS binaries"
  [ ${#test_apt[@]} -eq 0 ] || $SUDO apt-get install -y -qq "${test_apt[@]}" >/dev/null ||
    echo "setup: cannot install ${test_apt[*]}; their tests skip"
fi

if [ "$mode" = fmu ]; then
  cargo build --release --quiet -p loli-fmu
  exit 0
fi

# The venv: the main job's packages, and the test tools on top for `test`.
req=requirements.txt probe="import fmpy, numpy, matplotlib, ziglang, dask.distributed, pyarrow, scipy"
if [ "$mode" = test ]; then
  req=requirements-test.txt probe="$probe, pytest, xdist, libcosimpy, fmu_manipulation_toolbox"
fi
[ -x .venv/bin/python ] || python3 -m venv .venv
if ! .venv/bin/python -c "$probe" 2>/dev/null || [ ! -x .venv/bin/cargo-zigbuild ]; then
  .venv/bin/pip install -q --disable-pip-version-check -r "$req"
fi

cargo build --release --quiet
# The other platforms, after the host build: `loli pack` takes a cross build older than the
# host build for stale.
bash scripts/build-platforms.sh

if [ "$mode" = test ]; then
  # A third master: the Rust fmi-sim (co-simulation and Model Exchange). No registry this
  # project reaches has a prebuilt binary, so it is compiled once (cargo keeps it).
  export PATH="$HOME/.cargo/bin:$PATH"
  command -v fmi-sim >/dev/null 2>&1 || cargo install --locked --quiet fmi-sim --version 0.7.0 ||
    echo "setup: fmi-sim does not build here; its test skips"
fi
