#!/usr/bin/env bash
# The Blender extension's tests (blender/tests) in a real, headless Blender: PyPI `bpy` 5.2.3
# under the pyenv Python 3.13. Creates the venv (.venv313, or $BLENDER_VENV) when missing,
# installs bpy, pytest and maturin into it, builds the extension zip with blender/build.py (the
# cagegen wheel is built from python/ with maturin) and runs pytest; exits non-zero on failure.
# Usage: scripts/blender-tests.sh [PYTEST ARGS...]
# Needs: a Rust toolchain, pyenv with Python 3.13.0 (or $PYTHON313). The shared meshes are read
# from ../shared/meshes or $CAGEGEN_MESHES (the test that needs one skips without it).
set -euo pipefail
cd "$(dirname "$0")/.."
python313="${PYTHON313:-$(pyenv root 2>/dev/null)/versions/3.13.0/bin/python3.13}"
venv="${BLENDER_VENV:-.venv313}"
if [ ! -x "$venv/bin/python" ]; then
  "$python313" -m venv "$venv"
fi
"$venv/bin/python" -m pip install -q --upgrade pip
"$venv/bin/python" -m pip install -q "bpy==5.2.3" "pytest>=8" "maturin>=1.16,<2"
out=target/blender-extension
# One target folder with the Rust and Python tests (see scripts/python-tests.sh).
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
rm -f "$out"/cagegen-*.zip
zip=$("$venv/bin/python" blender/build.py "$out" | tail -n 1)
echo "extension: $zip"
CAGEGEN_BLENDER_ZIP="$zip" "$venv/bin/python" -m pytest blender/tests -rs "$@"
