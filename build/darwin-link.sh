#!/usr/bin/env bash
# Linker for the macOS dylibs: LLVM's ld64.lld, with rustc's export list cut down to the FMI
# functions (rustc also exports fmi-sys's `callback_log`; zig's own Mach-O linker ignores
# export lists altogether), and libSystem from the stubs scripts/build-platforms.sh writes.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
args=()
next_is_list=0
for a in "$@"; do
  if [[ $next_is_list == 1 && -f "$a" ]]; then
    grep -E '^_?fmi[23]' "$a" > "$a.fmi" || true
    mv "$a.fmi" "$a"
  fi
  next_is_list=0
  [[ "$a" == "-exported_symbols_list" ]] && next_is_list=1
  args+=("$a")
done
exec ld64.lld-14 "${args[@]}" -L "$here/target/darwin-stubs" -install_name @rpath/libloli_fmu.dylib
