#!/usr/bin/env bash
# Writes copies of scenes that use the mesh variant of the project's Panda
# (assets/panda_mesh_description, written by assets/panda/make_panda_urdf.py --mesh) instead of the
# primitive one, into OUTDIR, with the scenes' relative asset paths made absolute.
# Usage: tools/mesh_panda_scenes.sh OUTDIR [SCENE.json ...]   (default: yellow_cuboid, pringles_push, collaborative)
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
out="${1:?usage: tools/mesh_panda_scenes.sh OUTDIR [SCENE.json ...]}"
shift
scenes=("$@")
[ ${#scenes[@]} -gt 0 ] || scenes=("$root/scenes/yellow_cuboid.json" "$root/scenes/pringles_push.json" "$root/scenes/collaborative.json")
mkdir -p "$out"
for scene in "${scenes[@]}"; do
  name="$(basename "$scene" .json)"
  sed -e "s#\"\.\./assets/panda/panda\.urdf\"#\"$root/assets/panda_mesh_description/urdf/panda.urdf\"#g" \
      -e "s#\"\.\./assets/#\"$root/assets/#g" "$scene" > "$out/${name}_mesh_panda.json"
  echo "$out/${name}_mesh_panda.json"
done
