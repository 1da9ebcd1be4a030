#!/usr/bin/env bash
# The README's tightness table: cages of exactly 250 vertices (about 500 faces) for the meshes
# Nested Cages was measured on, with their volume ratio and Hausdorff distance (cage to mesh,
# over the mesh's bounding-box diagonal) and the triangles' shape (share with a smallest angle
# under 10 degrees, median smallest angle). Usage: scripts/tightness.sh [MESH_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
meshes="${1:-../shared/meshes}"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cargo build --release -q -p cagegen-cli
echo "| mesh | faces | volume ratio | Hausdorff | under 10 degrees | median smallest angle | seconds |"
echo "|---|---|---|---|---|---|---|"
for m in torus.STL fandisk.obj Kitten.off elephant.obj horse.ply; do
  target/release/cagegen cage "$meshes/$m" -o "$work/c.obj" --homeomorphic --target-vertices 250 \
    --report "$work/r.json" -q
  python3 - "$m" "$work/r.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[2]))
t = r["check"]["tightness"]
s = r["check"]["cage"]["shape"]
print("| %s | %d | %.3f | %.1f%% | %.1f%% | %.1f | %.1f |" % (sys.argv[1], r["cage_faces"],
      t["volume_ratio"], 100 * t["hausdorff"], 100 * s["under_10_degrees"],
      s["median_smallest_angle"], r["seconds"]["total"]))
PY
done
