#!/usr/bin/env bash
# Build the uhp-py wheel (one abi3 wheel for CPython >= 3.9, x86_64 Linux,
# tagged with the oldest manylinux policy it satisfies) and the sdist.
#   tools/build-wheel.sh [OUT_DIR]      (default: $CARGO_TARGET_DIR/wheels or target/wheels)
# Needs the Rust toolchain and maturin (pip install 'maturin>=1.9.4,<2';
# $MATURIN names another one). Prints the files with their sizes.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-${CARGO_TARGET_DIR:-$PWD/target}/wheels}
MATURIN=${MATURIN:-maturin}
mkdir -p "$OUT"
rm -f "$OUT"/uhp_py-*.whl "$OUT"/uhp_py-*.tar.gz
# --release with the workspace's release profile (the same build as
# `cargo build --release`, so the daemon's dependencies are reused);
# pyproject.toml strips the symbols. maturin checks the extension against
# the manylinux policies and tags the wheel with the oldest one it meets.
"$MATURIN" build --release --manifest-path crates/uhp-py/Cargo.toml --out "$OUT"
"$MATURIN" sdist --manifest-path crates/uhp-py/Cargo.toml --out "$OUT"
ls -l "$OUT"/uhp_py-*
