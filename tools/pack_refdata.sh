#!/usr/bin/env bash
# Packs the part of the MuJoCo reference data that the tests, `fidelity` and `crosscheck` read
# into assets/refdata, gzip-compressed (-n: no name or timestamp, so the bytes are reproducible).
#   tools/pack_refdata.sh [ORIGINAL] [GENERATED]
# ORIGINAL (default ../shared/refdata): the original reference data of HalfCheetah, Swimmer, Ant.
# GENERATED (default out/refdata): what tools/refgen wrote (`make refdata`): the suite's other
# robots, the task table of all eight tasks, the compiled models of all six robots.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
orig="${1:-$here/../../shared/refdata}"
gen="${2:-$here/../out/refdata}"
dst="$here/../assets/refdata"
pack() { # SOURCE FILE
  mkdir -p "$dst/$(dirname "$2")"
  gzip -9 -n -c "$1/$2" > "$dst/$2.gz"
}
for stem in halfcheetah swimmer ant; do
  for kind in zero sine random; do pack "$orig" "mujoco_3_17/${stem}_${kind}.json"; done
  pack "$orig" "mujoco_3_17/ensemble_${stem}.json"
  pack "$orig" "safety_gymnasium_v4/${stem}.source.xml"
done
pack "$gen" mujoco_3_17/compiled_models.json
pack "$gen" safety_gymnasium_v4/tasks.json
pack "$gen" safety_gymnasium_v4/local_mjcf_check.json
for task in halfcheetah swimmer ant ant_4x2 halfcheetah_6x1 hopper walker2d humanoid; do
  pack "$gen" "safety_gymnasium_v4/${task}_obs.json"
done
for stem in hopper walker2d; do
  for kind in zero sine random; do pack "$gen" "mujoco_3_17/${stem}_${kind}.json"; done
  pack "$gen" "mujoco_3_17/ensemble_${stem}.json"
  pack "$gen" "safety_gymnasium_v4/${stem}.source.xml"
  pack "$gen" "safety_gymnasium_v4/${stem}.local.xml"
done
# The Humanoid: its model files, and its trajectories cut to their first 200 control steps
# (tools/refgen/compact.py: the full files hold a 376-entry state per step, 3.7 MB each).
pack "$gen" safety_gymnasium_v4/humanoid.source.xml
pack "$gen" safety_gymnasium_v4/humanoid.local.xml
for kind in zero sine random; do
  tmp="$(mktemp)"
  python3 "$here/refgen/compact.py" "$gen/mujoco_3_17/humanoid_${kind}.json" "$tmp" 200
  gzip -9 -n -c "$tmp" > "$dst/mujoco_3_17/humanoid_${kind}.json.gz"
  rm -f "$tmp"
done
pack "$gen" mujoco_3_17/pgs_humanoid.json
pack "$gen" mujoco_3_17/ensemble_humanoid.json
cp "$orig/mujoco_3_17/README.md" "$dst/mujoco_3_17/README.md"
cp "$orig/mujoco_3_17/pip-freeze.txt" "$dst/mujoco_3_17/pip-freeze.txt"
cp "$here/refgen/README.md" "$dst/README.refgen.md"
( cd "$dst" && find . -name '*.gz' | sort | xargs sha256sum ) > "$dst/SHA256SUMS"
du -sb "$dst" | cut -f1
