#!/usr/bin/env bash
# What this machine runs in the background between sessions, in order, each resumable: the
# protocol (issue 28; its baselines and first tuning round pinned to the build they ran with, its
# second tuning round and shielded stage to the build that records the applied action in buffer
# D), then the suite's reference runs (issue 30; that same build, which knows all eight tasks and
# plans the Humanoid's filter inside its ±0.4 ctrlrange).
# A fresh checkout has no out/bin: build each pinned revision in a worktree first,
#   git worktree add --detach /tmp/b-REV REV && (cd /tmp/b-REV && cargo build --release)
#   cp /tmp/b-REV/target/release/deepsafempc out/bin/deepsafempc-REV
# Restart after a session ends with
#   setsid nohup tools/background.sh > out/sweeps/background.log 2>&1 < /dev/null &
set -uo pipefail
cd "$(dirname "$0")/.."
tools/protocol.sh out/bin/deepsafempc-5e6ec5a out/bin/deepsafempc-ff929ea out/bin/deepsafempc-ff929ea
tools/suite.sh out/bin/deepsafempc-ff929ea
