#!/usr/bin/env bash
# The README's target table: for every shared mesh, the homeomorphic cage sequence of exactly
# 1000, 250 and 100 vertices (one run per mesh), each cage checked twice, by cagegen's own checker
# (in the run report) and by tests/helpers/independent_check.py (libigl and CGAL, no shared code).
# Prints one row per mesh; exits 1 if any cage misses its count, is invalid to either checker, or
# (for meshes whose genus is defined) has another genus than the mesh.
# Usage: scripts/targets.sh [MESH_DIR [MESH...]]   (needs the Python packages of
# tests/helpers/requirements.txt)
set -euo pipefail
cd "$(dirname "$0")/.."
meshes="${1:-../shared/meshes}"
shift || true
if [ $# -eq 0 ]; then
  set -- torus.STL Kitten.off fandisk.obj elk.off fertility.off rocker-arm.obj elephant.obj \
    horse.ply bones.off bunny.ply stanford-bunny.obj armadillo.obj dragon_vrip_res2.ply igea.obj
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# CAGEGEN names a built binary to use instead (a sweep takes a while; a rebuild meanwhile would
# change it under the run).
if [ -z "${CAGEGEN:-}" ]; then
  cargo build --release -q -p cagegen-cli
  CAGEGEN=target/release/cagegen
fi
targets="1000 250 100"
echo "| mesh | mesh genus | genus at 1000 / 250 / 100 | valid (both checkers) | volume ratio at 1000 / 250 / 100 | Hausdorff at 1000 / 250 / 100 | seconds |"
echo "|---|---|---|---|---|---|---|"
status=0
for m in "$@"; do
  start=$(date +%s.%N)
  "$CAGEGEN" cage "$meshes/$m" -o "$work/c.obj" --homeomorphic \
    --target-vertices "${targets// /,}" --report "$work/r.json" -q
  end=$(date +%s.%N)
  for t in $targets; do
    python3 tests/helpers/independent_check.py "$meshes/$m" "$work/c-$t.obj" \
      --json "$work/i-$t.json" > /dev/null || true
  done
  python3 - "$m" "$work" "$(echo "$end - $start" | bc)" $targets <<'PY' || status=1
import json, sys
name, work, secs, targets = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4:]
genus, valid, ratio, hausdorff, ok = [], [], [], [], True
mesh_genus = None
for t in targets:
    r = json.load(open(f"{work}/r-{t}.json"))
    i = json.load(open(f"{work}/i-{t}.json"))
    mesh_genus = r["input"]["genus"]
    c = r["check"]["cage"]
    # Genus summed over the cage's components, as the independent checker gives it.
    g = None if None in c["genus"] else sum(c["genus"])
    both = r["valid"] and i["verdict"] == "VALID"
    exact = r["cage_vertices"] == int(t) == i["cage"]["vertices"]
    kept = mesh_genus is None or g == mesh_genus == i["cage"]["genus"]
    ok &= both and exact and kept
    shown = str(g) if c["components"] == 1 else f"{g} ({c['components']} parts)"
    genus.append(shown if exact else f"{shown}, {r['cage_vertices']} vertices")
    valid.append("yes" if both else "NO")
    tight = r["check"]["tightness"]
    ratio.append("n/a" if tight["volume_ratio"] is None else "%.2f" % tight["volume_ratio"])
    hausdorff.append("%.1f%%" % (100 * tight["hausdorff"]))
print("| %s | %s | %s | %s | %s | %s | %.0f |" % (
    name, "n/a" if mesh_genus is None else mesh_genus, " / ".join(genus), " / ".join(valid),
    " / ".join(ratio), " / ".join(hausdorff), secs))
sys.exit(0 if ok else 1)
PY
done
exit $status
