#!/usr/bin/env bash
# A cheap proxy for a training filter's cost, before spending a sweep on it: the shipped
# shielded Ant policy run *stochastically* (as training samples it) under candidate training
# filters (horizon T, margin kept), 30 episodes from reset seed 21000 (not an evaluation seed).
# Writes docs/results/training-filter-proxy/ant-h<T>-m<margin>.json (rendered by tools/tables.py).
#
#   tools/training_filter_proxy.sh [path/to/deepsafempc]
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-target/release/deepsafempc}"
out=docs/results/training-filter-proxy
mkdir -p "$out"
for cfg in "1 0.1" "1 0.15" "2 0.05" "2 0.1"; do
  set -- $cfg
  "$bin" eval --task ant-2x4 --policy assets/policies/ant-2x4-shielded --mpc filter \
    --mpc-settings "tools/shield/training-filter-proxy-h$1.json" --margin "$2" \
    --stochastic --seed 21000 --episodes 30 --json > "$out/ant-h$1-m$2.json"
  echo "T = $1, margin $2: $out/ant-h$1-m$2.json"
done
