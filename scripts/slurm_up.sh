#!/bin/sh
# Bring up a throwaway single-node SLURM cluster on this machine (CI, or trying profiles/slurm out):
# slurmctld + slurmd + munged, no accounting database, no systemd, no cgroups.
#
#   sh scripts/slurm_up.sh          # as root; state, spool and logs in $SLURM_DIR
#   sh scripts/slurm_down.sh        # stops it again (also what .ci/run's trap calls)
#
# SLURM_DIR (default ${TMPDIR:-/tmp}/dualstage-slurm) holds everything it writes, except
# /etc/slurm/slurm.conf, which must be there: the executor plugin's job steps strip SLURM_* variables,
# so SLURM_CONF alone fails inside jobs. The script refuses to replace a slurm.conf it did not write.
# Installs Debian's slurmctld slurmd slurm-client munge if they are missing (root, apt-get).
set -eu
D=${SLURM_DIR:-${TMPDIR:-/tmp}/dualstage-slurm}
CONF=/etc/slurm/slurm.conf
NODE=$(hostname -s)

[ "$(id -u)" = 0 ] || { echo "slurm_up: needs root (it starts the daemons and writes $CONF)" >&2; exit 2; }
if ! command -v slurmctld >/dev/null 2>&1 || [ ! -x /usr/sbin/munged ]; then
    command -v apt-get >/dev/null 2>&1 || { echo "slurm_up: no slurmctld and no apt-get to install it" >&2; exit 2; }
    echo "slurm_up: installing slurmctld slurmd slurm-client munge" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends slurmctld slurmd slurm-client munge >/dev/null
fi
MARK="# written by dualstage's scripts/slurm_up.sh"
if [ -e "$CONF" ] && ! grep -qF "$MARK" "$CONF"; then
    echo "slurm_up: $CONF exists and is not this script's; refusing to replace a real cluster's configuration" >&2
    exit 2
fi
if sinfo -h >/dev/null 2>&1; then
    echo "slurm_up: a SLURM controller already answers; run scripts/slurm_down.sh first" >&2
    exit 2
fi

# the node offers what the machine has: all cores, and the memory less 10 % for the system
cpus=$(nproc)
mem_mb=$(awk '/^MemTotal:/ { printf "%d", $2 / 1024 * 0.9 }' /proc/meminfo)
rm -rf "$D"
mkdir -p "$D/etc" "$D/state" "$D/spool/slurmd-$NODE" "$D/log" /etc/slurm
cat > "$D/etc/slurm.conf" <<EOF
$MARK: one node, one partition, no accounting
ClusterName=dualstage-ci
SlurmctldHost=$NODE(127.0.0.1)
SlurmUser=root
SlurmctldPort=6817
SlurmdPort=6818
AuthType=auth/munge
StateSaveLocation=$D/state
SlurmdSpoolDir=$D/spool/slurmd-%n
SlurmctldPidFile=$D/state/slurmctld.pid
SlurmdPidFile=$D/state/slurmd-%n.pid
SlurmctldLogFile=$D/log/slurmctld.log
SlurmdLogFile=$D/log/slurmd.log
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
# the cgroup plugins fail in containers without a cgroup mount of their own
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
NodeName=$NODE NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=debug Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF
ln -sf "$D/etc/slurm.conf" "$CONF"

# munge authenticates the daemons and the client commands to each other
if [ ! -s /etc/munge/munge.key ]; then
    mungekey --create 2>/dev/null || /usr/sbin/create-munge-key -f
    chown munge:munge /etc/munge/munge.key
    chmod 400 /etc/munge/munge.key
fi
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then  # a munged already running is used as it is
    install -d -o munge -g munge -m 755 /run/munge
    runuser -u munge -- /usr/sbin/munged   # its pid in /run/munge/munged.pid
    cp /run/munge/munged.pid "$D/state/munged.pid"   # ours: slurm_down.sh stops it
    munge -n | unmunge >/dev/null
fi

slurmctld
slurmd
i=0
until sinfo -h -o %t 2>/dev/null | grep -qx idle; do
    i=$((i + 1))
    if [ "$i" -gt 60 ]; then
        echo "slurm_up: the node did not become idle in 30 s; the logs:" >&2
        tail -n 20 "$D/log/slurmctld.log" "$D/log/slurmd.log" >&2 || true
        exit 1
    fi
    sleep 0.5
done
echo "slurm_up: node $NODE idle in partition debug ($cpus CPUs, $mem_mb MB); logs in $D/log"
