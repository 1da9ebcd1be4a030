#!/usr/bin/env bash
# Every test of the project, from a fresh machine with a Rust toolchain, python3 (3.11+) and
# pyenv's Python 3.13 (for Blender): the Rust workspace, the lean core build, the Python
# package against its installed wheel (with Ray), and the Blender extension in a headless
# Blender (PyPI bpy). Each part installs what it needs; the first failure stops the run.
#   scripts/test.sh            everything
#   scripts/test.sh rust       only the Rust tests (also: python, blender)
set -euo pipefail
cd "$(dirname "$0")/.."
parts=("${@:-rust python blender}")
for part in ${parts[@]}; do
  echo "== $part tests"
  case $part in
    rust)
      cargo test --release --workspace
      # The core without its optional features: builds, and stays lean.
      cargo build --release -q -p cagegen --no-default-features
      deps=$(cargo tree -p cagegen --no-default-features -e normal --prefix none | sed 's/ (\*)//' | sort -u | wc -l)
      echo "core dependencies (cagegen included): $deps"
      [ "$deps" -le 26 ] || { echo "the core has $((deps - 1)) normal dependencies, more than 25"; exit 1; }
      ;;
    python) scripts/python-tests.sh ;;
    blender) scripts/blender-tests.sh ;;
    *) echo "unknown part $part (rust, python or blender)"; exit 2 ;;
  esac
done
