#!/usr/bin/env bash
# Builds and installs the Python package (python/, pyo3 + maturin) with its Ray and test
# extras into a virtual environment, then runs its tests (python/tests) against the installed
# wheel. Needs only a Rust toolchain and python3 (3.11 or newer); everything else comes from
# PyPI. Exits non-zero when the install or a test fails.
#
#   scripts/python-tests.sh [pytest arguments]
#
# PYTHON picks the interpreter (default python3); CAGEGEN_PY_VENV the environment's folder
# (default target/python-venv, reused between runs); CAGEGEN_MESHES the shared test meshes
# (default ../shared/meshes; the tests that need them skip, saying why, when absent).
set -euo pipefail
cd "$(dirname "$0")/.."

python=${PYTHON:-python3}
venv=${CAGEGEN_PY_VENV:-target/python-venv}

"$python" -c 'import sys; assert sys.version_info >= (3, 11), sys.version' \
    || { echo "python-tests: $python is older than 3.11" >&2; exit 2; }
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
py="$venv/bin/python"
# One target folder with the Rust tests: the crates both build are compiled once.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
"$py" -m pip install --quiet --upgrade pip
# Binary wheels only for the dependencies (Ray and pyarrow have no quick source build); the
# package itself is built from source by maturin (pip builds a local folder anew every time).
echo "python-tests: installing ./python[ray,test] (the first build of the wheel takes minutes)"
"$py" -m pip install --quiet --only-binary=numpy,ray,pyarrow,pandas,trimesh \
    "./python[ray,test]"
"$py" -c 'import cagegen, sys; print("python-tests: cagegen from", cagegen.__file__, "on", sys.version.split()[0])'

# From the repo root, so that python/cagegen (the source, without the compiled module) is not
# on sys.path in place of the installed package.
exec "$py" -m pytest python/tests -q -p no:cacheprovider --durations=8 "$@"
