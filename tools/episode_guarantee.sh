#!/usr/bin/env bash
# The deployment filter's per-episode guarantee (`MpcSettings::episode_guarantee`) on the shipped
# shielded policies. The shipped online predictors predate the error quantiles, so each is first
# calibrated: its one-step underprediction of the thresholded velocity is measured on transitions
# recorded under its own deployment filter on calibration reset seeds 60000–60009 (`eval
# --transitions`, then `predictor eval --calibrated`). Then, with the calibrated predictor,
# deterministic evaluations at each guarantee level (and without one) on the tuning reset seeds
# 20000–20009 and the reporting seeds 50000–50009 (those of the shipped evaluations). No time
# budget (`--time-budget-ms 1e9`): nothing may depend on how busy the machine is. Writes
# docs/results/episode-guarantee/<robot>-{calibration,q<level>-seed<seed>}.json (rendered by
# tools/tables.py); the calibrated predictors go to out/episode-guarantee/.
#
#   tools/episode_guarantee.sh [path/to/deepsafempc] [task ...]   (default: all three)
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-target/release/deepsafempc}"
shift || true
tasks=("${@:-halfcheetah-2x3 ant-2x4 swimmer-2x1}")
out=docs/results/episode-guarantee
work=out/episode-guarantee
mkdir -p "$out" "$work"
for task in ${tasks[@]}; do
  robot="${task%%-*}"
  policy="assets/policies/$task-shielded"
  "$bin" eval --task "$task" --policy "$policy" --mpc filter --mpc-settings "$policy/mpc_settings.json" \
    --time-budget-ms 1e9 --seed 60000 --episodes 10 --transitions "$work/$robot-calibration.safetensors" \
    --json > /dev/null
  "$bin" predictor eval --model "$policy/predictor.safetensors" \
    --transitions "$work/$robot-calibration.safetensors" --k 1 \
    --calibrated "$work/$robot-predictor.safetensors" --json > "$out/$robot-calibration.json.tmp"
  mv "$out/$robot-calibration.json.tmp" "$out/$robot-calibration.json"
  for level in none 0.99 0.995; do
    settings="$work/$robot-settings-$level.json"
    python3 - "$policy/mpc_settings.json" "$level" "$settings" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
if sys.argv[2] != "none":
    s["episode_guarantee"] = float(sys.argv[2])
json.dump(s, open(sys.argv[3], "w"), indent=2)
PY
    for seed in 20000 50000; do
      file="$out/$robot-q$level-seed$seed.json"
      if "$bin" eval --task "$task" --policy "$policy" --mpc filter --mpc-settings "$settings" \
        --predictor "$work/$robot-predictor.safetensors" --time-budget-ms 1e9 \
        --seed "$seed" --episodes 10 --json > "$file.tmp" 2> "$work/stderr"; then
        mv "$file.tmp" "$file"   # a failed run leaves no truncated JSON behind
      else
        # The filter refuses a guarantee its model cannot give: record why.
        python3 -c 'import json, sys; print(json.dumps({"refused": sys.stdin.readline().strip()}))' \
          < "$work/stderr" > "$file"
        rm -f "$file.tmp"
      fi
      echo "$task, guarantee $level, reset seeds $seed+: $file"
    done
  done
done
