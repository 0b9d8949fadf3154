#!/usr/bin/env bash
# Builds mpscript and runs the example wave on the simulator (paced in real time).
set -euo pipefail
cd "$(dirname "$0")"
cargo build --release --locked --bin mpscript
exec ./target/release/mpscript run scripts/wave.rhai "$@"
