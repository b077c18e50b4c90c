#!/usr/bin/env bash
# Each shipped MAPPO policy evaluated on the backend it was trained on and on the other one, the
# same deterministic episodes on both (reset seeds 10000.., EPISODES of them, 100 by default:
# with 10, one fall of the Ant moves "return kept" by 8 %), one `eval --json` per policy and
# backend into docs/results/transfer/<name>-own.json and <name>.json. Needs a
# `--features mujoco` build (make mujoco). `tools/tables.py` renders the learning chapter's
# transfer table from them.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-target/release/deepsafempc}
EPISODES=${EPISODES:-100}
OUT=docs/results/transfer
mkdir -p "$OUT"
for p in halfcheetah-2x3 halfcheetah-2x3-mujoco ant-2x4 ant-2x4-mujoco swimmer-2x1; do
  task=${p%-mujoco}
  case $p in *-mujoco) own=mujoco other=rapier;; *) own=rapier other=mujoco;; esac
  "$BIN" eval --task "$task" --policy "assets/policies/$p" --backend "$own" --episodes "$EPISODES" --seed 10000 --json > "$OUT/$p-own.json"
  "$BIN" eval --task "$task" --policy "assets/policies/$p" --backend "$other" --episodes "$EPISODES" --seed 10000 --json > "$OUT/$p.json"
done
echo "rows in $OUT; render: python3 tools/tables.py --write docs/src/learning.md"
