#!/usr/bin/env bash
# Tuning the economic deployment filter's reward weight β (`optimise_safe_plans`: every step is
# optimised, trading ‖a − a_policy‖² against β × predicted reward) on a shipped shielded policy,
# deterministic, 10 episodes on each of two tuning reset-seed sets (20000, 21000; the sweeps and
# the shipped evaluations report on 50000). β = 0 is the task's shipped plain deployment filter
# (its settings with `optimise_safe_plans` on, which changes nothing at β = 0). Writes
# docs/results/economic-filter-tuning/<robot>-beta<β>-seed<seed>.json (rendered by
# tools/tables.py). No time budget (`--time-budget-ms 1e9`): the tuning must not depend on how busy
# the machine is (the Ant's rows, measured with the default 40 ms budget on an idle machine, had
# no time-budget fallback, so they are the same either way).
#
#   tools/economic_filter_tuning.sh [path/to/deepsafempc] [task ...]   (default: ant-2x4)
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-target/release/deepsafempc}"
shift || true
tasks=("${@:-ant-2x4}")
out=docs/results/economic-filter-tuning
mkdir -p "$out"
for task in "${tasks[@]}"; do
  # The filter each policy ships with, and a β grid on the scale of the task's reward per step
  # (the Swimmer's is ~100 times smaller than the others').
  case "$task" in
    ant-2x4) settings=tools/shield/economic-deployment-filter.json; betas="0 0.3 0.5 1 3";;
    halfcheetah-2x3) settings=tools/shield/economic-deployment-filter-$task.json; betas="0 0.3 0.5 1 3";;
    swimmer-2x1) settings=tools/shield/economic-deployment-filter-$task.json; betas="0 1 3 10 30";;
    *) echo "no deployment filter for $task" >&2; exit 2;;
  esac
  for seed in 20000 21000; do
    for beta in $betas; do
      file="$out/${task%%-*}-beta$beta-seed$seed.json"
      "$bin" eval --task "$task" --policy "assets/policies/$task-shielded" --mpc filter \
        --mpc-settings "$settings" --reward-weight "$beta" \
        --time-budget-ms 1e9 --seed "$seed" --episodes 10 --json > "$file.tmp"
      mv "$file.tmp" "$file"   # a failed run leaves no truncated JSON behind
      echo "$task, β = $beta, reset seed $seed: $file"
    done
  done
done
