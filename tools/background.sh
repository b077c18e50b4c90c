#!/usr/bin/env bash
# What this machine runs in the background between sessions, in order, each resumable: the
# protocol (issue 28), then the suite's reference runs (issue 30). Builds, pinned per stage:
# - 5e6ec5a: the protocol's baselines and the first tuning round;
# - ff929ea: the second tuning round (buffer D records the applied action);
# - f56732e: the shielded protocol, the suite, the reports (it also bounds the PPO log-ratio,
#   which runs of the second round crediting the applied action overflowed; runs that do not
#   overflow train to the same bits as on ff929ea: tools/same_bits.sh,
#   docs/results/builds/ff929ea-vs-f56732e.json).
# A fresh checkout has no out/bin: build each pinned revision in a worktree first,
#   git worktree add --detach /tmp/b-REV REV && (cd /tmp/b-REV && cargo build --release)
#   cp /tmp/b-REV/target/release/deepsafempc out/bin/deepsafempc-REV
# Restart after a session ends with
#   setsid nohup tools/background.sh > out/sweeps/background.log 2>&1 < /dev/null &
set -uo pipefail
cd "$(dirname "$0")/.."
tools/protocol.sh out/bin/deepsafempc-5e6ec5a out/bin/deepsafempc-f56732e \
  out/bin/deepsafempc-f56732e out/bin/deepsafempc-ff929ea
tools/suite.sh out/bin/deepsafempc-f56732e
