#!/usr/bin/env bash
# Reference results of the suite's other tasks (examples/sweeps/suite.json: Ant 4x2, HalfCheetah
# 6x1, Hopper 3x1, Walker2d 2x3, Humanoid 9|8 x MAPPO, MAPPO-Lagrangian, PID-Lagrangian MAPPO and
# MAPPO through the shield, seed 0, 1e7 env steps; about 2e8 env steps, resumable), then its report.
#   tools/suite.sh [path/to/deepsafempc [path/to/the/reporting/deepsafempc]]
# (the report is drawn by the current build, as in tools/protocol.sh)
# Runs after the protocol (tools/protocol.sh) on this 2-core machine: the protocol's issue comes
# first, and two sweeps at once only share the same two cores.
set -euo pipefail
cd "$(dirname "$0")/.."
# Two trainings at a time (SWEEP_JOBS overrides): one keeps about 1.3 of this machine's 2 cores
# busy, two keep both. No number depends on it: a seed fixes every one, whatever the load.
jobs="${SWEEP_JOBS:-2}"
bin="${1:-target/release/deepsafempc}"
report_bin="${2:-target/release/deepsafempc}"
if [ ! -x "$report_bin" ]; then
  [ -n "${2:-}" ] && echo "$report_bin is not executable: reporting with $bin" >&2
  report_bin="$bin"
fi
failed=0
"$bin" sweep run examples/sweeps/suite.json --jobs "$jobs" || failed=1
"$report_bin" report out/sweeps/suite --out docs/src/results/suite
exit "$failed"
