#!/usr/bin/env bash
# Why the Swimmer needs its policy trained through the shield: the deployment filter on policies
# that were not (the protocol's MAPPO-Lagrangian and PID-Lagrangian MAPPO, seed 4, 1e7 env steps,
# each with the predictor its protocol job fitted) and on the shipped policy that was, planning on
# the learned predictor and on the simulator itself (the true dynamics, finite-difference
# Jacobians), at horizons 2, 5 and 10. The settings are each policy's deployment filter's (the
# protocol's defaults for the baselines, mpc_settings.json for the shipped policy) with only the
# horizon and the model changed. 10 deterministic episodes on the tuning reset seeds 20000–20009,
# no time budget. A diagnosis, not a tuning: nothing here picks a setting the protocol runs.
# Writes docs/results/swimmer-filter/<policy>-<dynamics>-h<H>.json and index.json (rendered by
# tools/tables.py as swimmer-filter).
#
#   tools/swimmer_filter_study.sh [path/to/deepsafempc] [protocol jobs folder]
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-target/release/deepsafempc}"
jobs="${2:-out/sweeps/protocol/jobs}"
out=docs/results/swimmer-filter
mkdir -p "$out"
one() { find "$jobs" -maxdepth 1 -type d -name "$1" | sort | head -1; }
lag=$(one 'swimmer-2x1-mappo-lag25-s4-*'); pid=$(one 'swimmer-2x1-mappo-pidlag25-s4-*')
for d in "$lag" "$pid"; do
  [ -d "$d/train" ] && [ -f "$d/predictor/predictor.safetensors" ] \
    || { echo "no trained seed-4 Swimmer baseline with its predictor under $jobs" >&2; exit 1; }
done
shipped=assets/policies/swimmer-2x1-shielded
entries=()
for name in lagrangian pid-lagrangian shielded; do
  case $name in
    lagrangian) policy="$lag/train"; predictor="$lag/predictor/predictor.safetensors"; settings=();;
    pid-lagrangian) policy="$pid/train"; predictor="$pid/predictor/predictor.safetensors"; settings=();;
    shielded) policy="$shipped"; predictor="$shipped/predictor.safetensors"
              settings=(--mpc-settings "$shipped/mpc_settings.json");;
  esac
  for dynamics in learned simulator; do
    for h in 2 5 10; do
      file="$out/$name-$dynamics-h$h.json"
      "$bin" eval --task swimmer-2x1 --policy "$policy" --predictor "$predictor" --mpc filter \
        "${settings[@]}" --dynamics "$dynamics" --horizon "$h" --time-budget-ms 1e9 \
        --episodes 10 --seed 20000 --json > "$file.tmp"
      mv "$file.tmp" "$file"
      entries+=("{\"policy\": \"$name\", \"source\": \"$policy\", \"dynamics\": \"$dynamics\", \"horizon\": $h, \"file\": \"$(basename "$file")\"}")
    done
  done
  "$bin" eval --task swimmer-2x1 --policy "$policy" --episodes 10 --seed 20000 --json > "$out/$name-off.json"
done
{
  printf '{"revision": "%s", "command": "tools/swimmer_filter_study.sh", "runs": [\n' "$(git rev-parse --short HEAD)"
  (IFS=$',\n'; printf '%s\n' "${entries[*]}")
  printf ']}\n'
} > "$out/index.json"
python3 -m json.tool "$out/index.json" > /dev/null
