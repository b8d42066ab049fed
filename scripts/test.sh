#!/usr/bin/env bash
# Every test: set-up (apt packages, Python venv with pinned fmpy, release build), the Rust tests,
# then the FMUs through fmpy and libcosim.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo test --release --workspace --quiet 2>&1
.venv/bin/python -m pytest -q tests/python
