#!/usr/bin/env bash
# Fetches ONNX Runtime's shared library for `ort`'s load-dynamic: the `onnxruntime` wheel from
# PyPI (no model hub, no CDN), of which only onnxruntime/capi/libonnxruntime.so.<version> is
# kept, in .ort/lib/. Idempotent; prints the library's path. The stages find it there, or
# wherever ORT_DYLIB_PATH or a detector config's `runtime.library` points.
set -euo pipefail
cd "$(dirname "$0")/.."

version=1.31.1
lib=".ort/lib/libonnxruntime.so.${version}"
if [ ! -f "$lib" ]; then
  mkdir -p .ort/wheel .ort/lib
  if ! ls .ort/wheel/onnxruntime-${version}-*.whl >/dev/null 2>&1; then
    python3 -m pip download --quiet --no-deps --only-binary=:all: \
      --dest .ort/wheel "onnxruntime==${version}"
  fi
  wheel=$(ls .ort/wheel/onnxruntime-${version}-*.whl | head -n 1)
  python3 - "$wheel" "$lib" <<'PY'
import shutil, sys, zipfile
wheel, target = sys.argv[1], sys.argv[2]
name = "onnxruntime/capi/" + target.rsplit("/", 1)[1]
with zipfile.ZipFile(wheel) as z, z.open(name) as src, open(target + ".part", "wb") as dst:
    shutil.copyfileobj(src, dst)
shutil.move(target + ".part", target)
PY
  rm -rf .ort/wheel
fi
echo "$(pwd)/$lib"
