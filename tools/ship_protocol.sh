#!/bin/sh
# Ships the protocol's runs trained through the shield into assets/policies/<task>-shielded/
# (issue 28). The rule was fixed before the runs finished: the seed-0 run of each task, never
# the best seed, with the deployment filter's horizon and settings that its protocol job
# evaluated it with. Each folder is written and measured by tools/ship_shielded.sh (the run's
# policy, its online predictor, its training curves with the training episodes' cost,
# eval_filter.json and eval.json on reset seeds 50000–50009, by the current build). Two things
# differ from the sweep's evaluation: the build (the protocol's is pinned), and the time budget
# (a sweep evaluates without one; the shipped filter keeps the default, whose fallback a loaded
# machine can trigger). The tests and tables that read assets/policies run again after it.
#   tools/ship_protocol.sh [SWEEP_DIR]        (default: out/sweeps/protocol-shielded)
set -eu
cd "$(dirname "$0")/.."
dir=${1:-out/sweeps/protocol-shielded}
for task in halfcheetah-2x3 ant-2x4 swimmer-2x1; do
  jobs=$(find "$dir/jobs" -maxdepth 1 -type d -name "$task-mappo-shielded-*-s0-*" | sort)
  n=$(printf '%s\n' "$jobs" | grep -c . || true)
  [ "$n" -eq 1 ] || { echo "$task: $n seed-0 shielded jobs under $dir/jobs (one expected)" >&2; exit 1; }
  [ -f "$jobs/result.json" ] || { echo "$task: $jobs has not finished" >&2; exit 1; }
  # The job's one filter evaluation: its horizon and settings, as mpc_settings.json holds them.
  settings=$(python3 - "$jobs/job.json" <<'PY'
import json, sys
job = json.load(open(sys.argv[1]))
filters = [e for e in job["evals"] if e["mpc"] == "filter"]
if len(filters) != 1:
    sys.exit(f"{sys.argv[1]}: {len(filters)} filter evaluations (one expected)")
print(json.dumps({"horizon": filters[0]["horizon"], **filters[0].get("settings", {})}))
PY
)
  echo "$task: $jobs with $settings"
  tools/ship_shielded.sh "$jobs/train" "$task" "$settings"
done
