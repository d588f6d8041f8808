#!/usr/bin/env bash
# The test job: formatting, lints, docs, then every unit and integration test of the workspace.
set -euo pipefail
cd "$(dirname "$0")/.."

# How long each step took, on stderr (CI's time limit is the sum).
step() {
  local started=$SECONDS
  "$@"
  echo "test.sh: ${1} ${2:-} took $((SECONDS - started)) s" >&2
}

# ONNX Runtime for `ort`'s load-dynamic: libonnxruntime.so from the onnxruntime wheel on PyPI.
step scripts/setup-ort.sh >/dev/null
step cargo fmt --all -- --check
step cargo clippy --workspace --all-targets --locked -- -D warnings
# API docs without a warning (broken intra-doc links included), and Markdown whose every link
# stays inside the repository, with a README of at most 200 lines.
RUSTDOCFLAGS="-D warnings" step cargo doc --workspace --no-deps --locked --quiet
step python3 scripts/check_docs.py
# The multi-process tests start the stage binaries from target/debug.
step cargo build --workspace --bins --locked
if cargo nextest --version >/dev/null 2>&1; then
  step cargo nextest run --workspace --locked --no-fail-fast
else
  step cargo test --workspace --locked --no-fail-fast
fi
