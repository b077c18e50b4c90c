#!/bin/sh
# Copies a finished training run into assets/policies/<name>/ and measures it there.
#   tools/ship_policy.sh RUN_DIR TASK [NAME] [BACKEND]
# Writes policy.safetensors, run.json, learning_curves.{svg,csv}, and eval.json /
# eval_stochastic.json (10 episodes, reset seeds 10000..10009, deterministic / sampled actions)
# on BACKEND (rapier, the default, or mujoco: then built with --features mujoco).
set -eu
run=$1
task=$2
name=${3:-$2}
backend=${4:-rapier}
features=""
[ "$backend" = mujoco ] && features="--features mujoco"
dst=assets/policies/$name
mkdir -p "$dst"
cargo run --release -q $features -- plot "$run" > /dev/null
cp "$run/policy.safetensors" "$run/run.json" "$run/learning_curves.svg" "$run/learning_curves.csv" "$dst/"
ev="cargo run --release -q $features -- eval --task $task --policy $dst --episodes 10 --backend $backend"
$ev --json > "$dst/eval.json"
$ev --stochastic --json > "$dst/eval_stochastic.json"
$ev
