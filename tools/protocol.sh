#!/usr/bin/env bash
# The field's protocol end to end (about a day of this 2-core machine; every step resumes):
#   1. examples/sweeps/protocol.json: MAPPO, MAPPO-Lagrangian and PID-Lagrangian MAPPO at 1e7 env
#      steps × seeds 0–4 on the three tasks, with MAPPO + filter (the paper's recipe) among the
#      evaluations and snapshots every 1e6 steps;
#   2. examples/sweeps/protocol-tuning.json: the shielded candidates on tuning seeds 100–102, and
#      the Swimmer's Lagrangian baselines at lower limits; then its second round,
#      examples/sweeps/protocol-tuning-round2.json (the Swimmer's one-stage candidates refitting
#      their predictor every 2 iterations, crediting the proposed or the applied action, on the
#      build that records the applied action; same folder);
#   3. tools/select_shield_config.py: the rules pick one shielded configuration per task and, for
#      a Lagrangian baseline that missed the limit in step 1, its tuned limit, and write
#      examples/sweeps/protocol-shielded.json;
#   4. that sweep at 1e7 × seeds 0–4;
#   5. the reports (docs/src/results/protocol{,-shielded}).
#
#   tools/protocol.sh [path/to/deepsafempc [path/to/the/reporting/deepsafempc
#                     [path/to/the/shielded/deepsafempc [path/to/the/round-2/deepsafempc]]]]
#
# The third build (else the first) runs the shielded protocol, the fourth (else the third) the
# tuning's second round: the baselines and the first tuning round ran on the first build, the
# second round on a build whose buffer D records the applied action (CHANGELOG), and the
# shielded protocol on one that also bounds the PPO log-ratio (which that round's runs crediting
# the applied action overflowed; runs that do not overflow train to the same bits on both).
#
# The reports are drawn by the current build (the second argument, else target/release, else
# the first): reporting reads the jobs' JSON and changes none of their numbers, so it need not
# be the pinned build that trained them.
set -euo pipefail
cd "$(dirname "$0")/.."
# Two trainings at a time (SWEEP_JOBS overrides): one keeps about 1.3 of this machine's 2 cores
# busy, two keep both. No number depends on it: a seed fixes every one, whatever the load.
jobs="${SWEEP_JOBS:-2}"
bin="${1:-target/release/deepsafempc}"
report_bin="${2:-target/release/deepsafempc}"
shielded_bin="${3:-$bin}"
round2_bin="${4:-$shielded_bin}"
if [ ! -x "$report_bin" ]; then
  [ -n "${2:-}" ] && echo "$report_bin is not executable: reporting with $bin" >&2
  report_bin="$bin"
fi
# A failed job does not stop the sweeps after it (they are independent); the script fails at
# the end if any did, and rerunning it redoes only what is missing.
failed=0
"$bin" sweep run examples/sweeps/protocol.json --jobs "$jobs" || failed=1
"$bin" sweep run examples/sweeps/protocol-tuning.json --jobs "$jobs" || failed=1
"$round2_bin" sweep run examples/sweeps/protocol-tuning-round2.json --jobs "$jobs" || failed=1
# A candidate scores only with all its tuning seeds finished: one whose run failed (a training
# that diverges does so again when rerun) is left out, and select_shield_config.py lists it.
[ "$failed" = 0 ] || echo "a protocol or tuning job failed: its candidate is left out of the selection" >&2
python3 tools/select_shield_config.py out/sweeps/protocol-tuning
"$shielded_bin" sweep run examples/sweeps/protocol-shielded.json --jobs "$jobs" || failed=1
"$report_bin" report out/sweeps/protocol --out docs/src/results/protocol
"$report_bin" report out/sweeps/protocol-shielded --out docs/src/results/protocol-shielded
exit "$failed"
