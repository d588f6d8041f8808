#!/usr/bin/env bash
# The test job: formatting, lints, docs, then every unit and integration test of the workspace.
set -euo pipefail
cd "$(dirname "$0")/.."

# ONNX Runtime for `ort`'s load-dynamic: libonnxruntime.so from the onnxruntime wheel on PyPI.
scripts/setup-ort.sh >/dev/null
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --locked -- -D warnings
# API docs without a warning (broken intra-doc links included), and Markdown whose every link
# stays inside the repository, with a README of at most 200 lines.
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked --quiet
python3 scripts/check_docs.py
# The multi-process tests start the stage binaries from target/debug.
cargo build --workspace --bins --locked
if cargo nextest --version >/dev/null 2>&1; then
  cargo nextest run --workspace --locked --no-fail-fast
else
  cargo test --workspace --locked --no-fail-fast
fi
