#!/usr/bin/env bash
# Runs the three Jobs' commands (prepare-job.yaml, bake-job.yaml with two completion
# indexes, merge-job.yaml) as containers of the image sharing one folder, as the pods
# share the claim, then one process baking everything, and compares the two byte for
# byte. Needs docker and the image's base images (pulled, or present locally).
#   deploy/k8s/check-with-docker.sh [WORK_DIR]
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${1:-$(mktemp -d)}"
docker build -q -t irv:latest "$root" >/dev/null
rm -rf "$work/scene" "$work/out" "$work/one"
mkdir -p "$work/scene" "$work/out" "$work/one"
cp "$root/assets/scenes/open-yard.gltf" "$root/assets/env/sky.hdr" "$work/scene/"
# The yard's own settings at 64 rays, its sky map beside it, in tiles of 8 m (25 tiles).
sed -e 's/rays = 512/rays = 64/' -e 's#"../env/sky.hdr"#"sky.hdr"#' \
    "$root/assets/scenes/open-yard.toml" > "$work/scene/yard-tiles.toml"
printf '\n[tiles]\nsize = 8.0\n' >> "$work/scene/yard-tiles.toml"
bake=(irv bake /work/scene/open-yard.gltf --config /work/scene/yard-tiles.toml
      --backend cpu --quiet)
run() { docker run --rm -v "$work:/work" "$@"; }
run irv:latest "${bake[@]}" -o /work/out/world.irvset --prepare
for i in 0 1; do
    run -e JOB_COMPLETION_INDEX=$i -e SHARDS=2 irv:latest /bin/sh -c \
        "exec ${bake[*]} -o /work/out/world.irvset"' --shard "${JOB_COMPLETION_INDEX}/${SHARDS}"' &
done
wait
run irv:latest "${bake[@]}" -o /work/out/world.irvset --merge
run irv:latest "${bake[@]}" -o /work/one/world.irvset
count=0
for f in "$work"/one/*.irv "$work"/one/world.irvset; do
    cmp "$f" "$work/out/$(basename "$f")"
    count=$((count + 1))
done
echo "k8s check: $count files, prepare + 2 shards + merge byte-identical to one process"
