#!/usr/bin/env bash
# The test job: the Python stages' tests, formatting, lints, docs, then every unit and
# integration test of the workspace.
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
# The Python hardware stages' venv (.venv, pinned versions; python/): their own tests, and the
# multi-process tests that run them under the supervisor against python/fakes.
step scripts/setup-python.sh >/dev/null
step .venv/bin/python -m mypy --cache-dir=/dev/null --ignore-missing-imports --disallow-untyped-defs python/src
step .venv/bin/python -m pytest -q -p no:cacheprovider python/tests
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
