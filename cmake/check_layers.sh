#!/usr/bin/env bash
# The folder-level include graph of include/cadfit: prints it, and fails (exit 1) on an edge that
# does not run down the layer table below (the same table as README.md's "Layers"), on a cycle
# (which such an edge always is), and on a folder the table does not place.
set -euo pipefail
cd "$(dirname "$0")/../include/cadfit"
declare -A level=(
  [core]=0 [cloud]=1 [search]=2 [estimate]=3 [filter]=3 [image]=3
  [icp]=4 [cpd]=4 [scene]=4 [camera]=4 [mesh]=5 [metrics]=6 [io]=6
  [init]=7 [viz]=8 [fit]=8 [pipeline]=9
)
bad=0
echo "include graph of include/cadfit (folder [layer] -> folders it includes):"
for dir in */; do
  d=${dir%/}
  if [ -z "${level[$d]+x}" ]; then
    echo "check_layers: folder $d/ is not in the layer table" >&2
    bad=1
    continue
  fi
  deps=$(grep -rhoE '#include "cadfit/[a-z_]+/' "$d" | sed -E 's|#include "cadfit/||; s|/$||' |
    sort -u | grep -vx "$d" || true)
  line="  $d [${level[$d]}] ->"
  for e in $deps; do
    line+=" $e"
    if [ -z "${level[$e]+x}" ] || [ "${level[$e]}" -ge "${level[$d]}" ]; then
      echo "check_layers: $d/ [${level[$d]}] includes $e/ [${level[$e]:-?}]: $(grep -rlE "#include \"cadfit/$e/" "$d" | tr '\n' ' ')" >&2
      bad=1
    fi
  done
  echo "$line"
done
[ "$bad" -eq 0 ] && echo "check_layers: every include runs down the layer table"
exit "$bad"
