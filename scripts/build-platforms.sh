#!/usr/bin/env bash
# Builds the FMU runtime for the platforms beyond the host build, so that `loli pack` puts
# each into its FMI folder:
#   linux64  against a glibc 2.17 baseline (RHEL 7+, Ubuntu 14.04+): cargo-zigbuild and zig,
#            both from their Python wheels
#   win64    x86_64-pc-windows-gnu with Debian's mingw-w64
# Each missing tool is installed from the package registries; where one cannot be, the script
# says so and goes on with the others (the host build is always there).
set -uo pipefail
cd "$(dirname "$0")/.."
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
clang_inc=$(ls -d /usr/lib/llvm-*/lib/clang/*/include 2>/dev/null | sort -V | tail -1)
export PATH="$PWD/.venv/bin:$HOME/.cargo/bin:$PATH"

# linux64, glibc 2.17
# cargo-zigbuild and zig come from their wheels (requirements.txt), prebuilt
if ! command -v cargo-zigbuild >/dev/null || ! .venv/bin/python -c "import ziglang" 2>/dev/null; then
  .venv/bin/pip install -q --disable-pip-version-check "$(grep -m1 '^cargo-zigbuild==' requirements.txt)" "$(grep -m1 '^ziglang==' requirements.txt)" ||
    echo "build-platforms: cannot install cargo-zigbuild and zig; linux64 stays the host build (glibc of this machine)"
fi
if command -v cargo-zigbuild >/dev/null && .venv/bin/python -c "import ziglang" 2>/dev/null; then
  # bindgen (fmi-sys) runs clang for the target: it needs clang's own and the C library's headers.
  if BINDGEN_EXTRA_CLANG_ARGS="-I$clang_inc -I/usr/include/x86_64-linux-gnu -I/usr/include" \
    cargo zigbuild --release --quiet -p loli-fmu --target x86_64-unknown-linux-gnu.2.17; then
    # cargo leaves an up-to-date output as it was: the touch tells `loli pack` it matches the
    # host build's sources (a cross build older than the host build is taken as stale).
    touch target/x86_64-unknown-linux-gnu/release/libloli_fmu.so
    echo "build-platforms: linux64 (glibc 2.17) target/x86_64-unknown-linux-gnu/release/libloli_fmu.so"
  else
    echo "build-platforms: the glibc 2.17 build failed; linux64 stays the host build"
  fi
fi

# win64
if ! command -v x86_64-w64-mingw32-gcc >/dev/null; then
  ($SUDO apt-get install -y -qq gcc-mingw-w64-x86-64 >/dev/null) || echo "build-platforms: cannot install mingw-w64"
fi
if ! rustup target list --installed 2>/dev/null | grep -qx x86_64-pc-windows-gnu; then
  rustup target add x86_64-pc-windows-gnu >/dev/null 2>&1 || echo "build-platforms: the Rust target x86_64-pc-windows-gnu cannot be installed here; no win64 binary"
fi
if command -v x86_64-w64-mingw32-gcc >/dev/null && rustup target list --installed 2>/dev/null | grep -qx x86_64-pc-windows-gnu; then
  if BINDGEN_EXTRA_CLANG_ARGS_x86_64_pc_windows_gnu="-I$clang_inc" \
    CARGO_TARGET_X86_64_PC_WINDOWS_GNU_LINKER="$PWD/build/mingw-link.sh" \
    cargo build --release --quiet -p loli-fmu --target x86_64-pc-windows-gnu; then
    touch target/x86_64-pc-windows-gnu/release/loli_fmu.dll
    echo "build-platforms: win64 target/x86_64-pc-windows-gnu/release/loli_fmu.dll"
  else
    echo "build-platforms: the win64 build failed; no win64 binary"
  fi
fi
exit 0
