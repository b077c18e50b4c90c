#!/bin/sh
# Ships the protocol's runs trained through the shield into assets/policies/<task>-shielded/
# (issue 28). The rule was fixed before the runs finished: the seed-0 run of each task, never
# the best seed, with the deployment filter's horizon and settings that its protocol job
# evaluated it with. Each folder is written and measured by tools/ship_shielded.sh (the run's
# policy, its online predictor, its training curves with the training episodes' cost,
# eval_filter.json and eval.json on reset seeds 50000–50009, by the current build). Two things
# differ from the sweep's evaluation: the build (the protocol's is pinned), and the time budget
# (a sweep evaluates without one; the shipped filter keeps the default, whose fallback a loaded
# machine can trigger). The predictor is the one tools/deployment_predictor_study.py's rule picked
# for the task's configuration and filter on the tuning seeds
# (docs/results/deployment-predictor/protocol-tuning-choice.json): the run's online predictor, or
# the one the data loop fitted on the run's policy (`deployment_predictor_study.py run
# out/sweeps/protocol-shielded` writes it under out/deployment-predictor/protocol-shielded/).
# The tests and tables that read assets/policies run again after it.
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
  predictor=$(python3 - "$jobs" <<'PY'
import json, os, sys
sys.path.insert(0, "tools")
from select_shield_config import label
job_dir = sys.argv[1]
job = json.load(open(os.path.join(job_dir, "job.json")))
mode = next(e for e in job["evals"] if e["mpc"] == "filter")
choice = json.load(open("docs/results/deployment-predictor/protocol-tuning-choice.json"))
# The protocol's grids add snapshots to the tuning's configuration; the rest is the tuning's.
config = {k: v for k, v in job.get("config", {}).items() if k != "snapshot_every"}
key = (job["task"], job["method"], config, label(mode))
picks = [p for p in choice["picks"]
         if (p["task"], p["method"], p.get("config", {}), p["filter"]) == key]
if len(picks) != 1:
    sys.exit(f"{job_dir}: {len(picks)} deployment-predictor picks for its configuration and filter")
if picks[0]["pick"] == "online":
    print(os.path.join(job_dir, "train", "predictor.safetensors"))
else:
    fitted = os.path.join("out", "deployment-predictor", "protocol-shielded", os.path.basename(job_dir),
                          "fitted", "predictor.safetensors")
    if not os.path.isfile(fitted):
        sys.exit(f"{fitted} missing: run tools/deployment_predictor_study.py run out/sweeps/protocol-shielded")
    print(fitted)
PY
)
  echo "$task: $jobs with $settings and $predictor"
  tools/ship_shielded.sh "$jobs/train" "$task" "$settings" "$predictor"
done
