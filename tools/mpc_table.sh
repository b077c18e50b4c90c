#!/usr/bin/env bash
# The book's MPC comparison: every shipped policy with the filter off, on (learned and
# simulator dynamics) and in the paper's mode, on held-out seeds. Writes one `eval --json` per
# row into docs/results/mpc-table/ (each records its command and machine); `tools/tables.py`
# renders the book's table from them (renderer `mpc-table`).
# Usage: tools/mpc_table.sh [EPISODES] [SIM_EPISODES] [SEED]   (BACKEND=mujoco: the MuJoCo backend)
set -euo pipefail
cd "$(dirname "$0")/.."
EPISODES=${1:-10}
SIM_EPISODES=${2:-3}
SEED=${3:-50000}
BIN=${BIN:-target/release/deepsafempc}
BACKEND=${BACKEND:-rapier}
if [ "$BACKEND" = rapier ]; then OUT=docs/results/mpc-table; SUFFIX=; else OUT=docs/results/mpc-table-$BACKEND; SUFFIX=-$BACKEND; fi
mkdir -p "$OUT"
# A full run replaces the table: rows of policies no longer shipped must not linger.
[ -n "${TASKS:-}" ] || rm -f "$OUT"/*.json
row() { # name task policy extra-args...
  local name=$1 task=$2 policy=$3; shift 3
  "$BIN" eval --task "$task" --backend "$BACKEND" --policy "assets/policies/$policy" --seed "$SEED" --json "$@" > "$OUT/$name.json"
}
for t in ${TASKS:-halfcheetah-2x3 swimmer-2x1 ant-2x4}; do
  [ -d "assets/policies/$t$SUFFIX" ] || continue
  row "$t-mappo" "$t" "$t$SUFFIX" --episodes "$EPISODES"
  if [ "$BACKEND" = rapier ] && [ -d "assets/policies/$t-lag" ]; then
    row "$t-lag" "$t" "$t-lag" --episodes "$EPISODES"
    row "$t-lag-filter" "$t" "$t-lag" --episodes "$EPISODES" --mpc filter
  fi
  row "$t-filter" "$t" "$t$SUFFIX" --episodes "$EPISODES" --mpc filter
  row "$t-paper" "$t" "$t$SUFFIX" --episodes "$EPISODES" --mpc paper
  if [ "$BACKEND" = rapier ]; then
    row "$t-filter-sqp5" "$t" "$t" --episodes "$EPISODES" --mpc filter --iterations 5
    row "$t-filter-sim" "$t" "$t" --episodes "$SIM_EPISODES" --mpc filter --dynamics simulator --horizon 3
  fi
done
echo "rows in $OUT; render: python3 tools/tables.py --write docs/src/deepsafempc.md"
