#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, to try tools/slurm_campaign.sh (and for the test suite):
#   tools/slurm/local_cluster.sh start DIR   # prints: export SLURM_CONF=DIR/slurm.conf
#   tools/slurm/local_cluster.sh stop DIR
# Everything lives in DIR: a munge key and daemon on its own socket, slurm.conf (no cgroups:
# proctrack/linuxproc, task/none, no accounting), the daemons' state, spool and logs. Needs root
# (slurmd runs the jobs) and Debian's slurm-wlm and munge.
set -euo pipefail
action=${1:?start or stop}
dir=$(realpath -m "${2:?DIR}")
conf="$dir/slurm.conf"

stop() {
  if [ -f "$conf" ]; then SLURM_CONF="$conf" scontrol shutdown > /dev/null 2>&1 || true; fi
  for pidfile in "$dir/slurmd.pid" "$dir/slurmctld.pid" "$dir/munged.pid"; do
    if [ -f "$pidfile" ]; then kill "$(cat "$pidfile")" 2> /dev/null || true; fi
  done
  sleep 0.5
  for pidfile in "$dir/slurmd.pid" "$dir/slurmctld.pid" "$dir/munged.pid"; do
    if [ -f "$pidfile" ]; then kill -9 "$(cat "$pidfile")" 2> /dev/null || true; rm -f "$pidfile"; fi
  done
}

if [ "$action" = stop ]; then
  stop
  exit 0
fi
[ "$action" = start ] || { echo "usage: $0 start|stop DIR" >&2; exit 2; }
[ "$(id -u)" -eq 0 ] || { echo "$0: needs root (slurmd runs the jobs as their users)" >&2; exit 1; }
for program in munged slurmctld slurmd sinfo; do
  command -v "$program" > /dev/null || { echo "$0: $program not found (Debian: apt-get install slurm-wlm munge)" >&2; exit 1; }
done

mkdir -p "$dir/state" "$dir/spool" "$dir/log"
chmod 0700 "$dir"
head -c 1024 /dev/urandom > "$dir/munge.key"
chmod 0400 "$dir/munge.key"
munged --force --socket="$dir/munge.socket" --key-file="$dir/munge.key" --pid-file="$dir/munged.pid" \
  --log-file="$dir/log/munged.log" --seed-file="$dir/munged.seed" 2> "$dir/log/munged.err"

node=$(hostname -s)
port=$((20000 + RANDOM % 20000))
cat > "$conf" << CONF
ClusterName=thorgrasp
SlurmctldHost=$node
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$dir/munge.socket
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
SlurmctldPort=$port
SlurmdPort=$((port + 1))
NodeName=$node CPUs=$(nproc) State=UNKNOWN
PartitionName=local Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF

export SLURM_CONF="$conf"
slurmctld -f "$conf"
slurmd -f "$conf"
for _ in $(seq 100); do
  state=$(sinfo -h -o %T 2> /dev/null || true)
  if [ "$state" = idle ]; then
    echo "export SLURM_CONF=$conf"
    exit 0
  fi
  sleep 0.2
done
echo "$0: the node did not come up (state: ${state:-none}); logs in $dir/log" >&2
stop
exit 1
