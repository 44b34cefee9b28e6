#!/usr/bin/env bash
# A real single-node Slurm cluster for the Slurm executor's tests: this host is the
# controller and the only compute node.
#
#   .ci/slurm.sh start   installs Debian's slurm-wlm and munge if missing, writes the
#                        configuration, starts munged, slurmctld and slurmd, and waits until
#                        the node is idle (or fails with the daemons' log lines)
#   .ci/slurm.sh stop    stops the daemons
#   .ci/slurm.sh logs    prints the daemons' logs
#
# No cgroups are assumed (proctrack/linuxproc, task/none), root is the SlurmUser, the
# daemons talk over 127.0.0.1 (no name resolution of the host needed), and there
# is no slurmdbd (no sacct): the executor follows its tasks through squeue and the files the
# tasks write. Everything lives under $SLURM_CI_DIR (default /tmp/workbench-slurm).
set -euo pipefail

dir="${SLURM_CI_DIR:-/tmp/workbench-slurm}"
conf_dir=/etc/slurm

logs() {
    for f in "$dir"/slurmctld.log "$dir"/slurmd.log "$dir"/munged.log; do
        [ -f "$f" ] && { echo "--- $f (last 40 lines)"; tail -n 40 "$f"; }
    done
    return 0
}

install() {
    if ! command -v slurmctld > /dev/null || ! command -v munged > /dev/null; then
        echo "installing slurm-wlm and munge (Debian packages)"
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -qq
        apt-get install -y -qq slurm-wlm munge > "$dir/apt.log" 2>&1 \
            || { tail -n 20 "$dir/apt.log"; exit 1; }
    fi
}

stop() {
    for d in slurmd slurmctld munged; do
        pkill -x "$d" 2> /dev/null || true
    done
    for _ in $(seq 1 50); do
        running=no
        for d in slurmd slurmctld munged; do
            pgrep -x "$d" > /dev/null && running=yes
        done
        [ "$running" = no ] && return 0
        sleep 0.1
    done
    for d in slurmd slurmctld munged; do
        pkill -9 -x "$d" 2> /dev/null || true
    done
}

start() {
    mkdir -p "$dir"
    install
    stop
    host=$(hostname -s)
    cpus=$(nproc)
    mem_mb=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 * 9 / 10 ))
    mkdir -p "$conf_dir" "$dir/state" "$dir/spool" /run/munge /var/lib/munge /var/log/munge
    cat > "$conf_dir/slurm.conf" << EOF
# Written by .ci/slurm.sh: a single-node cluster on $host.
ClusterName=workbench-ci
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
DefMemPerCPU=1000
JobCompType=jobcomp/filetxt
JobCompLoc=$dir/jobcomp.log
ReturnToService=2
SchedulerType=sched/backfill
MaxArraySize=10001
KillWait=30
MinJobAge=30
SlurmctldTimeout=30
SlurmdTimeout=30
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=ci Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
    if [ ! -s /etc/munge/munge.key ]; then
        mkdir -p /etc/munge
        dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key status=none
    fi
    chown root:root /etc/munge/munge.key /etc/munge /var/lib/munge /var/log/munge /run/munge
    chmod 0400 /etc/munge/munge.key
    chmod 0700 /etc/munge /var/lib/munge /var/log/munge
    chmod 0755 /run/munge
    munged --force --log-file="$dir/munged.log" \
        || { echo "munged did not start"; logs; exit 1; }
    rm -rf "$dir/state" && mkdir -p "$dir/state"
    slurmctld -L "$dir/slurmctld.log" || { echo "slurmctld did not start"; logs; exit 1; }
    slurmd -L "$dir/slurmd.log" || { echo "slurmd did not start"; logs; exit 1; }
    for _ in $(seq 1 120); do
        state=$(sinfo -h -N -o '%T' 2> /dev/null | head -n 1 || true)
        if [ "$state" = "idle" ]; then
            echo "slurm: node $host idle ($cpus CPUs, ${mem_mb} MB), partition ci"
            return 0
        fi
        sleep 0.5
    done
    echo "slurm: node $host did not become idle within 60 s (state: ${state:-none})"
    logs
    exit 1
}

case "${1:-}" in
    start) start ;;
    stop) stop ;;
    logs) logs ;;
    *) echo "usage: $0 start|stop|logs"; exit 2 ;;
esac
