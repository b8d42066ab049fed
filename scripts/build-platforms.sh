#!/usr/bin/env bash
# Builds the FMU runtime for the platforms beyond the host build, so that `loli pack` puts
# each into its FMI folder:
#   linux64  against a glibc 2.17 baseline (RHEL 7+, Ubuntu 14.04+): cargo-zigbuild and zig,
#            both from their Python wheels
#   win64    x86_64-pc-windows-gnu with Debian's mingw-w64
#   aarch64-linux  against glibc 2.17 too, cargo-zigbuild with zig's own glibc headers
#   macOS    x86_64 and arm64 dylibs, compiled by rustc (C by zig cc), linked by LLVM's ld64.lld
#            against zig's libSystem stubs, and their universal (lipo) dylib for FMI 2.0's darwin64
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
    cargo zigbuild --release --quiet -p loli-fmu --target x86_64-unknown-linux-gnu.2.17 --target-dir target/zig; then
    # cargo-zigbuild compiles the build scripts otherwise than plain cargo does: in a target
    # folder of their own they are not rebuilt, and with them every target's fmi-sys, each time
    # the other kind of build runs. The binary goes where `loli pack` looks; the touch tells it
    # the build matches the host build's sources (a cross build older than the host build is
    # taken as stale).
    mkdir -p target/x86_64-unknown-linux-gnu/release
    cp target/zig/x86_64-unknown-linux-gnu/release/libloli_fmu.so target/x86_64-unknown-linux-gnu/release/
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

zig_inc=$(.venv/bin/python -c "import ziglang, os; print(os.path.join(os.path.dirname(ziglang.__file__), 'lib', 'libc'))" 2>/dev/null || true)
add_target() {
  rustup target list --installed 2>/dev/null | grep -qx "$1" || rustup target add "$1" >/dev/null 2>&1 ||
    { echo "build-platforms: the Rust target $1 cannot be installed here"; return 1; }
}

# aarch64-linux, glibc 2.17
if command -v cargo-zigbuild >/dev/null && [ -n "$zig_inc" ] && add_target aarch64-unknown-linux-gnu; then
  if BINDGEN_EXTRA_CLANG_ARGS="-I$clang_inc -I$zig_inc/include/aarch64-linux-gnu -I$zig_inc/include/generic-glibc -I$zig_inc/include/any-linux-any" \
    cargo zigbuild --release --quiet -p loli-fmu --target aarch64-unknown-linux-gnu.2.17 --target-dir target/zig; then
    mkdir -p target/aarch64-unknown-linux-gnu/release
    cp target/zig/aarch64-unknown-linux-gnu/release/libloli_fmu.so target/aarch64-unknown-linux-gnu/release/
    touch target/aarch64-unknown-linux-gnu/release/libloli_fmu.so
    echo "build-platforms: aarch64-linux (glibc 2.17) target/aarch64-unknown-linux-gnu/release/libloli_fmu.so"
  else
    echo "build-platforms: the aarch64-linux build failed; no aarch64-linux binary"
  fi
fi

# macOS. zig 0.17's own Mach-O linker ignores export lists (every Rust symbol would be
# exported), so LLVM's ld64.lld links; it reads zig's libSystem stubs once their arm64e
# targets are named arm64 (which is what zig itself takes them for).
if command -v ld64.lld-14 >/dev/null && command -v llvm-lipo-14 >/dev/null && [ -n "$zig_inc" ]; then
  mkdir -p target/darwin-stubs
  .venv/bin/python - "$zig_inc/darwin/libSystem.tbd" target/darwin-stubs/libSystem.tbd <<'PY'
import re, sys
s = open(sys.argv[1]).read()
s = re.sub(r',\s*arm64e\.x1-(macos|maccatalyst)', '', s)
s = re.sub(r'arm64e\.x1-(macos|maccatalyst),\s*', '', s)
open(sys.argv[2], 'w').write(s.replace('arm64e-macos', 'arm64-macos').replace('arm64e-maccatalyst', 'arm64-maccatalyst'))
PY
  for l in c m; do ln -sf libSystem.tbd "target/darwin-stubs/lib$l.tbd"; done
  built=()
  for arch in x86_64 aarch64; do
    triple=$arch-apple-darwin
    add_target "$triple" || continue
    var=$(echo "$triple" | tr 'a-z-' 'A-Z_')
    if env LOLI_ZIG_TARGET="$arch-macos" "CC_${triple//-/_}=$PWD/build/zig-cc.sh" "AR_${triple//-/_}=llvm-ar-14" \
      "CARGO_TARGET_${var}_LINKER=$PWD/build/darwin-link.sh" "CARGO_TARGET_${var}_RUSTFLAGS=-C linker-flavor=ld64.lld" \
      "BINDGEN_EXTRA_CLANG_ARGS_${triple//-/_}=-I$clang_inc -I$zig_inc/include/any-darwin-any" \
      cargo build --release --quiet -p loli-fmu --target "$triple"; then
      touch "target/$triple/release/libloli_fmu.dylib"
      built+=("target/$triple/release/libloli_fmu.dylib")
      echo "build-platforms: $arch-darwin target/$triple/release/libloli_fmu.dylib"
    else
      echo "build-platforms: the $triple build failed; no $arch-darwin binary"
    fi
  done
  if [ ${#built[@]} -eq 2 ]; then
    mkdir -p target/universal-apple-darwin/release
    llvm-lipo-14 -create "${built[@]}" -output target/universal-apple-darwin/release/libloli_fmu.dylib &&
      echo "build-platforms: darwin64 (universal x86_64 + arm64) target/universal-apple-darwin/release/libloli_fmu.dylib"
  fi
else
  echo "build-platforms: no ld64.lld-14 or llvm-lipo-14 (apt: lld-14, llvm-14); no macOS binaries"
fi
exit 0
