#!/usr/bin/env bash
# The virtual environment of the Python hardware stages (python/): .venv, with the pinned
# versions of python/requirements-test.txt and the svm-hw package installed editable, so that
# config/stretch.toml finds .venv/bin/svm-robot-stretch and .venv/bin/svm-camera-d405.
# pyrealsense2 needs libusb-1.0 (Debian's libusb-1.0-0), installed here when missing and
# this runs as root with apt-get. Idempotent; prints the venv's python.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    apt-get install -y -q libusb-1.0-0 >/dev/null 2>&1 \
      || { apt-get update -q >/dev/null 2>&1 && apt-get install -y -q libusb-1.0-0 >/dev/null; }
  else
    echo "setup-python.sh: pyrealsense2 needs libusb-1.0: install Debian's libusb-1.0-0" >&2
    exit 1
  fi
fi

stamp=.venv/.svm-requirements
want=$(cat python/requirements.txt python/requirements-test.txt python/pyproject.toml | sha256sum)
if [ ! -x .venv/bin/python ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  python3 -m venv .venv
  .venv/bin/python -m pip install --quiet --disable-pip-version-check \
    -r python/requirements-test.txt
  # setuptools comes with the venv: no build isolation, nothing else fetched.
  .venv/bin/python -m pip install --quiet --disable-pip-version-check \
    --no-deps --no-build-isolation -e python
  echo "$want" > "$stamp"
fi
echo "$(pwd)/.venv/bin/python"
