#!/usr/bin/env bash
# Packs the part of the MuJoCo reference data that the tests, `fidelity` and `crosscheck` read
# into assets/refdata, gzip-compressed (-n: no name or timestamp, so the bytes are reproducible).
#   tools/pack_refdata.sh [SOURCE]   (default ../shared/refdata)
set -euo pipefail
src="${1:-$(dirname "$0")/../../shared/refdata}"
dst="$(dirname "$0")/../assets/refdata"
files=(
  mujoco_3_17/compiled_models.json
  safety_gymnasium_v4/tasks.json
)
for stem in halfcheetah swimmer ant; do
  for kind in zero sine random; do files+=("mujoco_3_17/${stem}_${kind}.json"); done
  files+=("mujoco_3_17/ensemble_${stem}.json" "safety_gymnasium_v4/${stem}.source.xml")
done
for f in "${files[@]}"; do
  mkdir -p "$dst/$(dirname "$f")"
  gzip -9 -n -c "$src/$f" > "$dst/$f.gz"
done
cp "$src/mujoco_3_17/README.md" "$dst/mujoco_3_17/README.md"
cp "$src/mujoco_3_17/pip-freeze.txt" "$dst/mujoco_3_17/pip-freeze.txt"
( cd "$dst" && find . -name '*.gz' | sort | xargs sha256sum ) > "$dst/SHA256SUMS"
du -sb "$dst" | cut -f1
