#!/usr/bin/env bash
# Gathers the licences of the crates linked into the FMU binary (normal dependencies of
# loli-fmu, from `cargo tree`) into target/licenses: index.tsv (crate, version, licence
# expression, files) and each crate's own LICENSE*/COPYING*/NOTICE* files, as
# <crate>-<version>-<file>. `loli pack` puts the folder into documentation/licenses.
set -euo pipefail
cd "$(dirname "$0")/.."
out=target/licenses
tmp=$(mktemp -d target/.licenses.XXXXXX)
trap 'rm -rf "$tmp"' EXIT
printf 'crate\tversion\tlicense\tfiles\n' > "$tmp/index.tsv"
# name version licence manifest-dir, one line per crate linked into the binary
cargo tree -p loli-fmu -e normal,no-proc-macro --prefix none --format '{p}|{l}' --target all --no-dedupe 2>/dev/null | sed 's/ (\*)$//' | sort -u | while IFS='|' read -r pkg lic; do
  name=${pkg%% *}; rest=${pkg#* }; version=${rest%% *}; version=${version#v}
  dir=""
  case "$pkg" in
    *"("/*")"*) dir=$(sed -E 's/.*\((\/[^)]*)\).*/\1/' <<<"$pkg") ;;
  esac
  if [ -z "$dir" ]; then
    dir=$(ls -d "${CARGO_HOME:-$HOME/.cargo}"/registry/src/*/"$name-$version" 2>/dev/null | head -1 || true)
  fi
  files=()
  if [ -n "$dir" ] && [ -d "$dir" ]; then
    for f in "$dir"/LICENSE* "$dir"/LICENCE* "$dir"/COPYING* "$dir"/NOTICE* "$dir"/license* ; do
      [ -f "$f" ] || continue
      b="$name-$version-$(basename "$f")"
      cp "$f" "$tmp/$b"
      files+=("$b")
    done
  fi
  printf '%s\t%s\t%s\t%s\n' "$name" "$version" "${lic:-see the crate}" "${files[*]:-}" >> "$tmp/index.tsv"
done
# The Rust standard library is linked into the binary too.
rustdoc=$(rustc --print sysroot)/share/doc/rust
std_files=()
for f in "$rustdoc"/COPYRIGHT*.html "$rustdoc"/licenses/*; do
  [ -f "$f" ] && cp "$f" "$tmp/rust-std-$(basename "$f")" && std_files+=("rust-std-$(basename "$f")")
done
printf 'rust-std\t%s\tMIT OR Apache-2.0\t%s\n' "$(rustc --version | cut -d' ' -f2)" "${std_files[*]:-}" >> "$tmp/index.tsv"
rm -rf "$out"
mv "$tmp" "$out"
trap - EXIT
echo "licences of $(($(wc -l < "$out/index.tsv") - 1)) crates in $out"
