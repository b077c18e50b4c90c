#!/bin/sh
# Copies a run trained through the shield (`train --shield`) into assets/policies/<task>-shielded/
# with its deployment filter, and measures it there on reset seeds it was not tuned on.
#   tools/ship_shielded.sh RUN_DIR TASK 'MPC_SETTINGS_JSON' [PREDICTOR]
# Writes policy.safetensors, predictor.safetensors (the run's online predictor, or PREDICTOR: one
# the data loop fitted on the run's policy), run.json,
# metrics.jsonl, learning_curves.{svg,csv} (with the shield's panel), mpc_settings.json, and
# eval_filter.json / eval.json: 10 deterministic episodes, reset seeds 50000..50009, with the
# deployment filter / without it.
set -eu
run=$1
task=$2
settings=$3
predictor=${4:-$1/predictor.safetensors}
dst=assets/policies/$task-shielded
mkdir -p "$dst"
cargo run --release -q -- plot "$run" > /dev/null
cp "$run/policy.safetensors" "$run/run.json" "$run/metrics.jsonl" \
   "$run/learning_curves.svg" "$run/learning_curves.csv" "$dst/"
cp "$predictor" "$dst/predictor.safetensors"
printf '%s\n' "$settings" > "$dst/mpc_settings.json"
ev="cargo run --release -q -- eval --task $task --policy $dst --episodes 10 --seed 50000"
$ev --mpc filter --json > "$dst/eval_filter.json"
$ev --mpc off --json > "$dst/eval.json"
$ev --mpc filter
