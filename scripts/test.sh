#!/usr/bin/env bash
# The project's test command (README "Set-up"): everything CI runs, runnable by anyone.
# Installs nothing by hand-only steps: whatever the tests need is set up here.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }

step "formatting (cargo fmt --check)"
cargo fmt --all -- --check

step "lints (clippy, warnings are errors)"
cargo clippy --release --workspace --all-targets -- -D warnings

step "the core links with no std, no alloc, no C runtime (firmware-sim/nostd-check)"
cargo build --release --manifest-path firmware-sim/nostd-check/Cargo.toml

step "bare-metal images under QEMU (scripts/firmware.sh; the golden test reads their output)"
bash scripts/firmware.sh

step "tests (release build: the image and metric tests are heavy in debug)"
cargo test --release --workspace
step "accuracy regression of the shipped bundle (scripts/regression.sh)" && bash scripts/regression.sh
