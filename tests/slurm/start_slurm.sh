#!/usr/bin/env bash
# Start a single-node SLURM on this machine (no systemd): munged, slurmctld, slurmd on 127.0.0.1.
# Used by the SLURM workflow test (tests/workflow/test_slurm.py) and by .ci/run; needs root for apt and the daemons.
# Idempotent: a running cluster is left as it is. Prints the state directory it used.
set -euo pipefail
STATE=${SEGFLY_SLURM_STATE:-/tmp/segfly-slurm}
if command -v sinfo >/dev/null && sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
  echo "$STATE"; exit 0
fi
if ! command -v slurmctld >/dev/null; then
  apt-get install -y --no-install-recommends slurm-wlm slurmctld slurmd slurm-client munge >/dev/null \
    || { apt-get update >/dev/null && apt-get install -y --no-install-recommends slurm-wlm slurmctld slurmd slurm-client munge >/dev/null; }
fi
mkdir -p "$STATE"/{spool,ctld,log} /run/munge /etc/slurm
chown -R slurm:slurm "$STATE" 2>/dev/null || true
[ -s /etc/munge/munge.key ] || { dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key 2>/dev/null; }
chown munge:munge /etc/munge/munge.key /run/munge; chmod 400 /etc/munge/munge.key
pgrep -x munged >/dev/null || sudo -u munge /usr/sbin/munged 2>/dev/null || runuser -u munge -- /usr/sbin/munged
NODE=$(hostname -s)
CPUS=$(nproc)
MEM=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 512 ))
cat > /etc/slurm/slurm.conf <<CONF
ClusterName=segfly-ci
SlurmctldHost=${NODE}(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SchedulerType=sched/backfill
ReturnToService=2
StateSaveLocation=${STATE}/ctld
SlurmdSpoolDir=${STATE}/spool
SlurmctldPidFile=${STATE}/slurmctld.pid
SlurmdPidFile=${STATE}/slurmd.pid
SlurmctldLogFile=${STATE}/log/slurmctld.log
SlurmdLogFile=${STATE}/log/slurmd.log
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
MpiDefault=none
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
MinJobAge=300
KillWait=5
NodeName=${NODE} NodeAddr=127.0.0.1 CPUs=${CPUS} RealMemory=${MEM} State=UNKNOWN
PartitionName=ci Nodes=${NODE} Default=YES MaxTime=INFINITE State=UP
CONF
pgrep -x slurmctld >/dev/null || (setsid /usr/sbin/slurmctld -D > "$STATE/log/slurmctld.out" 2>&1 &)
sleep 1
pgrep -x slurmd >/dev/null || (setsid /usr/sbin/slurmd -D > "$STATE/log/slurmd.out" 2>&1 &)
for _ in $(seq 60); do
  if sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then echo "$STATE"; exit 0; fi
  sleep 1
done
echo "SLURM did not come up; logs in $STATE/log" >&2
tail -20 "$STATE"/log/*.log >&2 || true
exit 1
