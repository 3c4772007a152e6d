#!/bin/sh
# Stop the single-node SLURM cluster that scripts/slurm_up.sh started: cancel what is left, shut the
# daemons down, stop munged by its pid if slurm_up.sh started it, remove the /etc/slurm/slurm.conf
# link. Safe to run when nothing is up (.ci/run's trap calls it whatever failed); stops only the
# daemons of that cluster.
set -u
D=${SLURM_DIR:-${TMPDIR:-/tmp}/dualstage-slurm}
CONF=/etc/slurm/slurm.conf
ours=no
[ "$(readlink "$CONF" 2>/dev/null || true)" = "$D/etc/slurm.conf" ] && ours=yes
if [ "$ours" = no ]; then
    echo "slurm_down: $CONF is not slurm_up.sh's (SLURM_DIR=$D); nothing to stop"
    exit 0
fi

# by their pid files: a daemon that did not start, or already stopped, is skipped
pids=""
for f in "$D/state/slurmctld.pid" "$D"/state/slurmd-*.pid; do
    [ -s "$f" ] && pids="$pids $(cat "$f")"
done
scancel --full --user=root >/dev/null 2>&1 || true
scontrol shutdown >/dev/null 2>&1 || true
for pid in $pids; do  # give them 10 s to write their state and go, then insist
    i=0
    while kill -0 "$pid" 2>/dev/null && [ "$i" -lt 20 ]; do sleep 0.5; i=$((i + 1)); done
    kill -0 "$pid" 2>/dev/null && kill -KILL "$pid" 2>/dev/null
done
if [ -s "$D/state/munged.pid" ]; then  # only the munged slurm_up.sh started
    kill "$(cat "$D/state/munged.pid")" 2>/dev/null || true
fi
rm -f "$CONF"
echo "slurm_down: stopped (logs kept in $D/log)"
