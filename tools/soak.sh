#!/bin/sh
# The documented long soak (docs/reliability.md): 30 minutes of the simulated
# robot at 1 kHz in real time, MCAP logging on, a subscriber counting every
# cycle; VmRSS sampled from /proc, latency per 3-minute window printed.
# SOAK_SECONDS and SOAK_PACING (realtime | fast) override.
set -eu
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
UHP_SOAK_SECONDS="${SOAK_SECONDS:-1800}" UHP_SOAK_PACING="${SOAK_PACING:-realtime}" \
  cargo test --release -p uhp-daemon --test soak -- --nocapture
