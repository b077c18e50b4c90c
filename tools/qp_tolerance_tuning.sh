#!/usr/bin/env bash
# Clarabel's tolerance (`qp_tolerance`) against what it changes: each shipped policy with its own
# deployment filter (the MAPPO policies' T = 10 filters and the shielded policies' filters), one
# tolerance at a time laid over its `mpc_settings.json`, deterministic, 10 episodes on tuning reset
# seeds (default 20000; the sweeps and the shipped evaluations report on 50000). No time budget
# (`--time-budget-ms 1e9`): returns and costs depend on the seed alone; the interior-point
# iterations per QP (`mpc.mean_qp_iterations`) are the load-free measure of the solver's work.
# Writes docs/results/qp-tolerance/<policy>-tol<tolerance>-seed<seed>.json (rendered by
# tools/tables.py, table `qp-tolerance`).
#
# The rule, fixed before the runs: the loosest tolerance that, on every policy, keeps the return
# within 0.5 % of 1e-7's (or above it), the mean cost within +0.5 of 1e-7's, and the costliest
# episode at or under max(25, 1e-7's costliest).
#
#   tools/qp_tolerance_tuning.sh [path/to/deepsafempc] [seed]
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-target/release/deepsafempc}"
seed="${2:-20000}"
out=docs/results/qp-tolerance
mkdir -p "$out" out/qp-tolerance
policies="halfcheetah-2x3 ant-2x4 halfcheetah-2x3-shielded ant-2x4-shielded swimmer-2x1-shielded"
for policy in $policies; do
  task="${policy%-shielded}"
  for tol in 1e-7 1e-6 1e-5 1e-4; do
    # `--mpc-settings` replaces the folder's file: the shipped settings with the tolerance set.
    settings="out/qp-tolerance/$policy-tol$tol.json"
    python3 -c 'import json, sys; import os; f = sys.argv[1]; s = json.load(open(f)) if os.path.exists(f) else {}; s["qp_tolerance"] = float(sys.argv[2]); print(json.dumps(s))' \
      "assets/policies/$policy/mpc_settings.json" "$tol" > "$settings"
    file="$out/$policy-tol$tol-seed$seed.json"
    "$bin" eval --task "$task" --policy "assets/policies/$policy" --mpc filter \
      --mpc-settings "$settings" --time-budget-ms 1e9 --seed "$seed" --episodes 10 --json > "$file.tmp"
    mv "$file.tmp" "$file"   # a failed run leaves no truncated JSON behind
    echo "$policy, qp_tolerance $tol, reset seed $seed: $file"
  done
done
