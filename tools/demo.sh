#!/usr/bin/env bash
# Quick start, part 1: install, build, and run the main job on the built-in synthetic default:
# generate a sequence, scan it, write mesh + trajectory, print ATE and mesh error against GT.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$repo/tools/build.sh" vscan  # only the command line tool: the tests are tools/test.sh's
vscan="$repo/build/tools/vscan"
seq="$repo/synth_default"
out="$repo/out_default"
[ -f "$seq/groundtruth.txt" ] || "$vscan" synth "$seq" --frames 300 --seed 1
"$vscan" scan "$seq" -o "$out"
"$vscan" eval --gt "$seq/groundtruth.txt" --est "$out/trajectory.txt" \
  --mesh "$out/mesh.ply" --gt-mesh "$seq/gt_mesh.ply"
echo "demo: outputs in $out (open mesh.glb in any glTF viewer)"
