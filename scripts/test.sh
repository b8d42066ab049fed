#!/usr/bin/env bash
# Every test: the test set-up (scripts/setup.sh test: the main job's tools, pytest, the other
# masters, Wine, Chromium), the Rust tests (unit, C API, loop), then the FMUs through fmpy,
# libcosim, fmi-sim and Wine, pytest spread over the cores. Prints each phase's seconds.
set -euo pipefail
cd "$(dirname "$0")/.."
phase() {
  local name=$1 t0=$SECONDS
  shift
  "$@"
  echo "phase: $name $((SECONDS - t0)) s, $(df -Pm . | awk 'NR == 2 {print $4}') MB free"
}
phase set-up bash scripts/setup.sh test
phase "cargo test" cargo test --release --workspace --quiet
# A passed test's temporary folder is removed as it ends (a failed one's is kept to look at):
# the run needs a few hundred MB of disk beside the build, not the GB of every test's FMUs.
phase pytest .venv/bin/python -m pytest -q -n auto --dist loadgroup --durations=15 \
  -o tmp_path_retention_policy=failed tests/python
