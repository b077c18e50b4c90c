#!/usr/bin/env bash
# Does the Swimmer's first-round shielded policy swim by its mean action or by its sampling
# noise? Its tuning job (β 0.5, seed 100) evaluated its mean action (result.json: alone, and with
# the deployment filter h2, margin 0.4, budget margin 0.15); this evaluates the same policy,
# predictor, filter and reset seeds (20000–20009, no time budget) with sampled actions instead,
# on the build the job ran on. Writes docs/results/swimmer-noise/{off,filter}-stochastic.json.
#   tools/swimmer_noise_check.sh [path/to/deepsafempc] [tuning jobs folder]
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-out/bin/deepsafempc-5e6ec5a}"
jobs="${2:-out/sweeps/protocol-tuning/jobs}"
job=$(python3 - "$jobs" <<'PY'
import glob, json, os, sys
pattern = "swimmer-2x1-mappo-shielded-b0.5-budget_margin_fraction=0.15-margin_fraction=0.4-s100-*"
first = [d for d in sorted(glob.glob(os.path.join(sys.argv[1], pattern)))
         if json.load(open(os.path.join(d, "job.json"))).get("config", {}) == {}]
print(first[0] if first else "")
PY
)
[ -f "$job/train/policy.safetensors" ] || { echo "no trained first-round job under $jobs" >&2; exit 1; }
out=docs/results/swimmer-noise
mkdir -p "$out"
settings=$(mktemp)
echo '{"margin_fraction": 0.4, "budget_margin_fraction": 0.15}' > "$settings"
for mode in off filter; do
  extra=()
  [ "$mode" = filter ] && extra=(--horizon 2 --mpc-settings "$settings")
  "$bin" eval --task swimmer-2x1 --policy "$job/train" --predictor "$job/train/predictor.safetensors" \
    --mpc "$mode" "${extra[@]}" --time-budget-ms 1e9 --episodes 10 --seed 20000 --stochastic \
    --json > "$out/$mode-stochastic.json.tmp"
  mv "$out/$mode-stochastic.json.tmp" "$out/$mode-stochastic.json"
done
rm -f "$settings"
echo "{\"job\": \"$(basename "$job")\"}" > "$out/index.json"
