#!/usr/bin/env bash
# The test job: formatting, lints, then every unit and integration test of the workspace.
set -euo pipefail
cd "$(dirname "$0")/.."

# ONNX Runtime for `ort`'s load-dynamic: libonnxruntime.so from the onnxruntime wheel on PyPI.
scripts/setup-ort.sh >/dev/null
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --locked -- -D warnings
# The multi-process tests start the stage binaries from target/debug.
cargo build --workspace --bins --locked
if cargo nextest --version >/dev/null 2>&1; then
  cargo nextest run --workspace --locked --no-fail-fast
else
  cargo test --workspace --locked --no-fail-fast
fi
