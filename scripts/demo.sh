#!/usr/bin/env bash
# The main job: build the `svm` binary and render the wrist camera of all six task families
# of the simulated world, with a picture of what the camera saw.
#
# Usage: scripts/demo.sh [SEED] [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
seed="${1:-0}"
out="${2:-out/demo}"

cargo build --release --locked -p svm
./target/release/svm sim render --task all --seed "$seed" --out "$out"
./target/release/svm bench render --frames 30 --out "$out"
echo
echo "Picture: $out/overview.png (top: RGB with the gripper mask outlined in red and the true"
echo "target pixel as a green cross; bottom: depth in false colour, black = no depth)."
echo "Per family: $out/FAMILY/{rgb.png,depth.png,mask.png,meta.json}."
