#!/usr/bin/env bash
# Each shipped MAPPO policy evaluated on the backend it was not trained on (10 episodes, reset
# seeds 10000.., deterministic: the same episodes as its own eval.json), one `eval --json` per
# policy into docs/results/transfer/<name>.json. Needs a `--features mujoco` build (make mujoco).
# `tools/tables.py` renders the learning chapter's transfer table from them.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-target/release/deepsafempc}
OUT=docs/results/transfer
mkdir -p "$OUT"
for p in halfcheetah-2x3 halfcheetah-2x3-mujoco ant-2x4 ant-2x4-mujoco swimmer-2x1; do
  task=${p%-mujoco}
  case $p in *-mujoco) other=rapier;; *) other=mujoco;; esac
  "$BIN" eval --task "$task" --policy "assets/policies/$p" --backend "$other" --episodes 10 --seed 10000 --json > "$OUT/$p.json"
done
echo "rows in $OUT; render: python3 tools/tables.py --write docs/src/learning.md"
