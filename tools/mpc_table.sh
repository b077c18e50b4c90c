#!/usr/bin/env bash
# The book's MPC comparison: every shipped policy with the filter off, on (learned and
# simulator dynamics) and in the paper's mode, on held-out seeds. Writes out/mpc_table/*.json
# and prints a markdown table. Usage: tools/mpc_table.sh [EPISODES] [SIM_EPISODES] [SEED]
set -euo pipefail
cd "$(dirname "$0")/.."
EPISODES=${1:-10}
SIM_EPISODES=${2:-3}
SEED=${3:-50000}
BIN=${BIN:-target/release/deepsafempc}
OUT=out/mpc_table
mkdir -p "$OUT"
row() { # name task policy extra-args...
  local name=$1 task=$2 policy=$3; shift 3
  "$BIN" eval --task "$task" --policy "assets/policies/$policy" --seed "$SEED" --json "$@" > "$OUT/$name.json"
}
for t in ${TASKS:-halfcheetah-2x3 swimmer-2x1 ant-2x4}; do
  row "$t-mappo" "$t" "$t" --episodes "$EPISODES"
  if [ -d "assets/policies/$t-lag" ]; then
    row "$t-lag" "$t" "$t-lag" --episodes "$EPISODES"
    row "$t-lag-filter" "$t" "$t-lag" --episodes "$EPISODES" --mpc filter
  fi
  row "$t-filter" "$t" "$t" --episodes "$EPISODES" --mpc filter
  row "$t-filter-sqp5" "$t" "$t" --episodes "$EPISODES" --mpc filter --iterations 5
  row "$t-paper" "$t" "$t" --episodes "$EPISODES" --mpc paper
  row "$t-filter-sim" "$t" "$t" --episodes "$SIM_EPISODES" --mpc filter --dynamics simulator --horizon 3
done
python3 - "$OUT" <<'PY'
import json, sys, glob, os
out = sys.argv[1]
names = [("mappo", "MAPPO"), ("lag", "MAPPO-Lagrangian"), ("lag-filter", "MAPPO-Lagrangian + filter, learned, shipped settings (RTI)"), ("filter", "MAPPO + filter, learned, shipped settings (RTI)"),
         ("filter-sqp5", "MAPPO + filter, learned, shipped settings, 5 SQP it."), ("paper", "MAPPO + paper MPC, learned, shipped settings (RTI)"),
         ("filter-sim", "MAPPO + filter, simulator, T 3 RTI")]
print("| task | policy | episodes | return | cost | mean cost velocity | length | MPC median / p99 ms | fallbacks | action change |")
print("|---|---|---|---|---|---|---|---|---|---|")
for t in ["halfcheetah-2x3", "swimmer-2x1", "ant-2x4"]:
    for key, label in names:
        p = os.path.join(out, f"{t}-{key}.json")
        if not os.path.exists(p):
            continue
        r = json.load(open(p)); m = r["mpc"]
        mpc = "–" if m["mode"] == "off" else f'{m["median_ms"]:.2f} / {m["p99_ms"]:.2f}'
        fb = "–" if m["mode"] == "off" else str(m["fallbacks"])
        ch = "–" if m["mode"] == "off" else f'{m["mean_action_change"]:.3f}'
        print(f'| {t} | {label} | {len(r["episodes"])} | {r["mean_return"]:.1f} ± {r["std_return"]:.1f} | '
              f'{r["mean_cost"]:.1f} ± {r["std_cost"]:.1f} | {r["mean_velocity"]:.3f} | {r["mean_length"]:.0f} | {mpc} | {fb} | {ch} |')
PY
