#!/usr/bin/env bash
# The book's predictor table: each shipped predictor scored on transitions it never saw, from
# 10 filter-on episodes of its own policy (reset seeds 60000..): `eval --mpc filter
# --transitions F`, then `predictor eval --json` into docs/results/predictors/<policy>.json
# (with its command and machine). Training figures come from the policy folder's
# predictor_training.json. `tools/tables.py` renders the table (renderer `predictor-table`).
# Usage: tools/predictor_table.sh [EPISODES] [SEED]
set -euo pipefail
cd "$(dirname "$0")/.."
EPISODES=${1:-10}
SEED=${2:-60000}
BIN=${BIN:-target/release/deepsafempc}
OUT=docs/results/predictors
# The filter-on transitions stay in out/ (not in git), so the recorded command names a path
# that exists after the run.
TMP=out/predictor-table
mkdir -p "$OUT" "$TMP"
for p in halfcheetah-2x3:halfcheetah-2x3 halfcheetah-2x3:halfcheetah-2x3-lag swimmer-2x1:swimmer-2x1 ant-2x4:ant-2x4; do
  task=${p%%:*} policy=${p##*:}
  "$BIN" eval --task "$task" --policy "assets/policies/$policy" --mpc filter --episodes "$EPISODES" --seed "$SEED" \
    --transitions "$TMP/$policy.bin" --json > "$TMP/$policy-eval.json"
  "$BIN" predictor eval --model "assets/policies/$policy/predictor.safetensors" --transitions "$TMP/$policy.bin" --json \
    > "$OUT/$policy.json"
done
echo "rows in $OUT; render: python3 tools/tables.py --write docs/src/deepsafempc.md"
