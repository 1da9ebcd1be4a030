#!/usr/bin/env bash
# The README's tightness table: cages of exactly 250 vertices (about 500 faces) for the meshes
# Nested Cages was measured on, with their volume ratio and Hausdorff distance (cage to mesh,
# over the mesh's bounding-box diagonal). Usage: scripts/tightness.sh [MESH_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
meshes="${1:-../shared/meshes}"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cargo build --release -q -p cagegen-cli
echo "| mesh | faces | volume ratio | Hausdorff | seconds |"
echo "|---|---|---|---|---|"
for m in torus.STL fandisk.obj Kitten.off elephant.obj horse.ply; do
  target/release/cagegen cage "$meshes/$m" -o "$work/c.obj" --homeomorphic --target-vertices 250 \
    --report "$work/r.json" -q
  python3 - "$m" "$work/r.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[2]))
t = r["check"]["tightness"]
print("| %s | %d | %.3f | %.1f%% | %.1f |" % (sys.argv[1], r["cage_faces"], t["volume_ratio"],
      100 * t["hausdorff"], r["seconds"]["total"]))
PY
done
