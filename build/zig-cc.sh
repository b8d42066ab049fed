#!/usr/bin/env bash
# zig's C compiler for a cross target ($LOLI_ZIG_TARGET, e.g. aarch64-macos): cc-rs passes its
# own --target spelling (arm64-apple-macosx), which zig does not read, so it is dropped.
set -euo pipefail
args=()
for a in "$@"; do
  case "$a" in --target=*) ;; *) args+=("$a") ;; esac
done
exec "$(dirname "$0")/../.venv/bin/python" -m ziglang cc -target "$LOLI_ZIG_TARGET" "${args[@]}"
