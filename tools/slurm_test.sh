#!/usr/bin/env bash
# make slurm-test: a real single-node Slurm on this machine (Debian's slurm-wlm and munge),
# a small sweep submitted to it as an sbatch array, the same sweep run by the local runner,
# and the two result trees compared file by file. Needs root (apt, daemons); ~2-4 minutes.
#   tools/slurm_test.sh [SPEC]   (default examples/sweeps/slurm-test.json)
# The binary: $DEEPSAFEMPC_BIN if set, else target/release/deepsafempc (built if missing).
set -euo pipefail
cd "$(dirname "$0")/.."
spec="$(realpath "${1:-examples/sweeps/slurm-test.json}")"
bin="$(realpath "${DEEPSAFEMPC_BIN:-target/release/deepsafempc}" 2>/dev/null || true)"
if [ ! -x "$bin" ]; then cargo build --release; bin="$(realpath target/release/deepsafempc)"; fi

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  echo "== installing slurm-wlm and munge from Debian's packages"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq slurm-wlm munge >/dev/null
fi

work="$(mktemp -d /tmp/dsm-slurm.XXXXXX)"
host="$(hostname -s)"
cleanup() {
  [ -f "$work/slurmd.pid" ] && kill "$(cat "$work/slurmd.pid")" 2>/dev/null || true
  [ -f "$work/slurmctld.pid" ] && kill "$(cat "$work/slurmctld.pid")" 2>/dev/null || true
  [ -f "$work/munged.pid" ] && kill "$(cat "$work/munged.pid")" 2>/dev/null || true
}
trap cleanup EXIT

echo "== munge (authentication)"
mkdir -p "$work/munge"
dd if=/dev/urandom of="$work/munge/munge.key" bs=1024 count=1 2>/dev/null
chmod 400 "$work/munge/munge.key"
munged --force --key-file="$work/munge/munge.key" --socket="$work/munge/socket" \
  --pid-file="$work/munged.pid" --log-file="$work/munge/munged.log" --seed-file="$work/munge/seed"

echo "== slurm.conf for one node ($host, $(nproc) CPUs)"
mkdir -p "$work/state" "$work/spool"
mem=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 / 2 ))
cat > "$work/slurm.conf" <<CONF
ClusterName=dsm
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$work/munge/socket
CredType=cred/munge
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
# A test node: schedule as soon as a task ends (the defaults wait up to 30 s between passes).
SchedulerParameters=bf_interval=1,sched_interval=1
MpiDefault=none
ReturnToService=2
SlurmctldPort=16817
SlurmdPort=16818
NodeName=$host CPUs=$(nproc) RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$work/slurm.conf"

echo "== slurmctld, slurmd"
slurmctld -i
slurmd
for _ in $(seq 60); do
  if sinfo -h -o '%T' 2>/dev/null | grep -qE '^(idle|mixed)'; then break; fi
  sleep 1
done
sinfo

echo "== the sweep on Slurm"
"$bin" sweep plan "$spec" --out "$work/slurm-out"
# All CPUs per array task under Slurm (RAYON_NUM_THREADS = nproc) against one thread per job
# locally (--jobs nproc): the results must not depend on the thread count either.
"$bin" sweep emit "$spec" --slurm --out "$work/slurm-out" --cpus "$(nproc)" --throttle "$(nproc)" --time 00:30:00
start=$(date +%s)
sbatch --wait "$work/slurm-out/sweep.sbatch"
echo "slurm: $(( $(date +%s) - start )) s"
sacct >/dev/null 2>&1 || true

echo "== the same sweep on the local runner"
start=$(date +%s)
"$bin" sweep run "$spec" --out "$work/local-out" --jobs "$(nproc)"
echo "local: $(( $(date +%s) - start )) s"

echo "== Slurm against local"
"$bin" sweep compare "$work/slurm-out" "$work/local-out"
ls "$work/slurm-out/logs"
echo "slurm-test passed ($work)"
