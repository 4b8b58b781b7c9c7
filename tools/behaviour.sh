#!/usr/bin/env bash
# Records what a build of thorgrasp does, for comparing a redesign with the code before it:
#   tools/behaviour.sh THORGRASP_BINARY OUT_DIR [STRESS_EPISODES]
# runs every scene of scenes/ once from its fixed seed (OUT_DIR/fixed/NAME.json) and, unless
# STRESS_EPISODES is 0, `stress` over seeds 1..STRESS_EPISODES (default 20) of each paper scene
# (OUT_DIR/stress/NAME/). Then tools/compare_summaries.py BEFORE AFTER says whether they agree.
set -euo pipefail
binary=$(realpath "$1")
out=$2
episodes=${3:-20}
cd "$(dirname "$0")/.."
mkdir -p "$out/fixed" "$out/stress"

for scene in scenes/*.json; do
  name=$(basename "$scene" .json)
  "$binary" run "$scene" --quiet --summary "$out/fixed/$name.json" > /dev/null
  echo "fixed $name done" >&2
done

if [ "$episodes" -gt 0 ]; then
  for name in yellow_cuboid pringles_push measuring_tape lashing_strap collaborative handover; do
    "$binary" stress "scenes/$name.json" --episodes "$episodes" --jobs 2 --quiet --out "$out/stress/$name" > /dev/null
    echo "stress $name done" >&2
  done
fi
