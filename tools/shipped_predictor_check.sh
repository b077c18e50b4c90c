#!/usr/bin/env bash
# The look at the shipped shielded policies that preceded the rule of
# tools/deployment_predictor_study.py: each deployed with its shipped online predictor and with
# one the data loop fits on it (`predictor fit` with its defaults: 16 perturbed episodes, two
# filter-on rounds of 4, seed 1e6, the policy's own mpc_settings.json), on the tuning reset
# seeds 20000–20009 with its deployment filter and no time budget. Writes
# docs/results/deployment-predictor/shipped/<task>-{online,data-loop}.json; the fitted
# predictors go to out/deployment-predictor/shipped/.
#
#   tools/shipped_predictor_check.sh [path/to/deepsafempc]
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-target/release/deepsafempc}"
out=docs/results/deployment-predictor/shipped
work=out/deployment-predictor/shipped
mkdir -p "$out" "$work"
for task in halfcheetah-2x3 ant-2x4 swimmer-2x1; do
  policy="assets/policies/$task-shielded"
  "$bin" predictor fit --task "$task" --policy "$policy" --out "$work/$task" --json > /dev/null
  for which in online data-loop; do
    predictor="$policy/predictor.safetensors"
    [ "$which" = data-loop ] && predictor="$work/$task/predictor.safetensors"
    "$bin" eval --task "$task" --policy "$policy" --predictor "$predictor" --mpc filter \
      --mpc-settings "$policy/mpc_settings.json" --time-budget-ms 1e9 --episodes 10 --seed 20000 \
      --json > "$out/$task-$which.json.tmp"
    mv "$out/$task-$which.json.tmp" "$out/$task-$which.json"
  done
done
