#!/usr/bin/env bash
# What this machine runs in the background between sessions, in order, each resumable: the
# protocol (issue 28; pinned to the build its first jobs ran with), then the suite's reference
# runs (issue 30; a build that knows all eight tasks, the Humanoid's unequal agents included).
# Restart after a session ends with
#   setsid nohup tools/background.sh > out/sweeps/background.log 2>&1 < /dev/null &
set -uo pipefail
cd "$(dirname "$0")/.."
tools/protocol.sh out/bin/deepsafempc-5e6ec5a
tools/suite.sh out/bin/deepsafempc-e058c98
