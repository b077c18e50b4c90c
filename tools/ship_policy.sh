#!/bin/sh
# Copies a finished training run into assets/policies/<name>/ and measures it there.
#   tools/ship_policy.sh RUN_DIR TASK [NAME]
# Writes policy.safetensors, run.json, learning_curves.{svg,csv}, and eval.json /
# eval_stochastic.json (10 episodes, reset seeds 10000..10009, deterministic / sampled actions).
set -eu
run=$1
task=$2
name=${3:-$2}
dst=assets/policies/$name
mkdir -p "$dst"
cargo run --release -q -- plot "$run" > /dev/null
cp "$run/policy.safetensors" "$run/run.json" "$run/learning_curves.svg" "$run/learning_curves.csv" "$dst/"
cargo run --release -q -- eval --task "$task" --policy "$dst" --episodes 10 --json > "$dst/eval.json"
cargo run --release -q -- eval --task "$task" --policy "$dst" --episodes 10 --stochastic --json > "$dst/eval_stochastic.json"
cargo run --release -q -- eval --task "$task" --policy "$dst" --episodes 10
