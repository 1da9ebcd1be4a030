#!/usr/bin/env bash
# Do two builds of cagegen make the same cages? Runs both binaries on every shared mesh in three
# modes (the default cage, --homeomorphic, and --homeomorphic --target-vertices 250) and compares
# the cage files byte for byte. A refactor that claims to change no cage shows it with this.
# Usage: scripts/same-cages.sh OLD_BINARY NEW_BINARY [MESH_DIR [MESH...]]
# Prints one line per mesh and mode; exits 1 if any pair differs or either run fails.
set -uo pipefail
old="$1" new="$2"
meshes="${3:-$(dirname "$0")/../../shared/meshes}"
shift 3 2>/dev/null || shift $#
if [ $# -eq 0 ]; then
  set -- torus.STL Kitten.off fandisk.obj elk.off fertility.off rocker-arm.obj elephant.obj \
    horse.ply bones.off bunny.ply stanford-bunny.obj armadillo.obj dragon_vrip_res2.ply igea.obj
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
status=0
for m in "$@"; do
  for mode in default homeomorphic target250; do
    case $mode in
      default) args=() ;;
      homeomorphic) args=(--homeomorphic) ;;
      target250) args=(--homeomorphic --target-vertices 250) ;;
    esac
    for side in old new; do
      bin=$old; [ $side = new ] && bin=$new
      "$bin" cage "$meshes/$m" -o "$work/$side.obj" -q "${args[@]}" 2>"$work/$side.err"
      echo $? >"$work/$side.rc"
    done
    if [ "$(cat "$work/old.rc")" != 0 ] || [ "$(cat "$work/new.rc")" != 0 ]; then
      echo "$m $mode: FAILED (exit $(cat "$work/old.rc") / $(cat "$work/new.rc"))"; status=1
    elif cmp -s "$work/old.obj" "$work/new.obj"; then
      echo "$m $mode: identical ($(grep -c '^v ' "$work/new.obj") vertices)"
    else
      echo "$m $mode: DIFFERENT"; status=1
    fi
    rm -f "$work"/*.obj
  done
done
exit $status
