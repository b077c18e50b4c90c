#!/usr/bin/env bash
# Tuning the economic deployment filter's reward weight β (`optimise_safe_plans`: every step is
# optimised, trading ‖a − a_policy‖² against β × predicted reward) on the shipped shielded Ant,
# deterministic, 10 episodes on each of two tuning reset-seed sets (20000, 21000; the sweeps
# report on 50000). β = 0 is the shipped deployment filter. Writes
# docs/results/economic-filter-tuning/ant-beta<β>-seed<seed>.json (rendered by tools/tables.py).
#
#   tools/economic_filter_tuning.sh [path/to/deepsafempc]
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-target/release/deepsafempc}"
out=docs/results/economic-filter-tuning
mkdir -p "$out"
for seed in 20000 21000; do
  for beta in 0 0.3 0.5 1 3; do
    "$bin" eval --task ant-2x4 --policy assets/policies/ant-2x4-shielded --mpc filter \
      --mpc-settings tools/shield/economic-deployment-filter.json --reward-weight "$beta" \
      --seed "$seed" --episodes 10 --json > "$out/ant-beta$beta-seed$seed.json"
    echo "β = $beta, reset seed $seed: $out/ant-beta$beta-seed$seed.json"
  done
done
