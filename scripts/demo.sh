#!/usr/bin/env bash
# The main job: build the SVM binaries, run one simulated light-button episode (a clicked
# target, tracked, with the project's best method `svm+tool+click`: the push tool measured in
# the wrist camera and the click refined to its button) and one knob-cabinet episode (a
# semantic target, found by the ONNX detector, with the paper's method `svm`) end to end
# through the real multi-process pipeline, and render the wrist camera of all six task families.
#
# Usage: scripts/demo.sh [SEED] [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
# Seed 3 by default: both its episodes succeeded in our runs. With the grasp starts derived
# from the paper's protocol (the default scene file since issue 35) the knob episode of seeds 1,
# 2, 4 and 5 fails (on seed 1 the grasp closes beside the knob), a fair picture of a failure.
seed="${1:-3}"
out="${2:-out/demo}"

mkdir -p "$(dirname "$out")"
# ONNX Runtime for the detector: libonnxruntime.so from the onnxruntime wheel on PyPI.
scripts/setup-ort.sh >/dev/null
cargo build --release --locked --workspace --bins
./target/release/svm run --task light-button --seed "$seed" --method svm+tool+click --out "$out" | tee "$out.json"
./target/release/svm run --task knob-cabinet --seed "$seed" --out "$out" > "$out-knob.json"
./target/release/svm sim render --task all --seed "$seed" --out "$out/scenes" > /dev/null
echo
echo "Episode result: $out.json"
echo "Episode picture: $out/light-button-$seed-svm+tool+click.png (top: wrist frames over time with the"
echo "  gripper mask in red, the tracked target in yellow, the true target in green, the tool"
echo "  tip in blue, and a phase bar; bottom: the same frames after the inpainter)."
echo "Semantic episode: $out-knob.json and $out/knob-cabinet-$seed-svm.png (the goal is the label"
echo "  \"knob\"; the yellow ring is the detector's choice on every frame)."
echo "Scenes: $out/scenes/overview.png (one start view per task family)."
echo "The paper's method on the same button: ./target/release/svm run --task light-button --seed $seed --method svm"
