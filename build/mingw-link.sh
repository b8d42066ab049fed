#!/usr/bin/env bash
# Linker for the win64 DLL: mingw-w64's gcc, with rustc's export list (.def) cut down to the
# FMI functions. rustc also exports fmi-sys's `callback_log`, and a PE DLL has no version script.
set -euo pipefail
for a in "$@"; do
  def=${a#-Wl,}
  if [[ "$def" == *.def && -f "$def" ]]; then
    awk '/^EXPORTS/ || /^[[:space:]]*"?fmi[23]/ || !/^[[:space:]]/' "$def" > "$def.fmi" && mv "$def.fmi" "$def"
  fi
done
exec x86_64-w64-mingw32-gcc "$@"
