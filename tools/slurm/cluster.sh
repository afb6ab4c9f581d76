#!/usr/bin/env bash
# A one-node Slurm cluster on localhost, for the Slurm executor's test (and for trying
# `--executor slurm` without a cluster). Needs root, Debian's slurm-wlm and munge
# (scripts/test.sh installs them).
#
#   tools/slurm/cluster.sh start DIR   # writes DIR/slurm.conf, starts munged (if not running),
#                                      # slurmctld and slurmd, waits until the node is idle
#   tools/slurm/cluster.sh stop DIR    # cancels every job, waits, stops the daemons it started
#
# Clients need SLURM_CONF=DIR/slurm.conf. State, spool and logs stay under DIR. The
# scheduler settings make short jobs and requeues start within about a second.
set -euo pipefail
cmd="${1:-}"
dir="${2:-}"
[ -n "$cmd" ] && [ -n "$dir" ] || { echo "usage: $0 start|stop DIR" >&2; exit 2; }
here="$(cd "$(dirname "$0")" && pwd)"

start() {
    for tool in slurmctld slurmd munged sinfo; do
        command -v "$tool" >/dev/null || [ -x "/usr/sbin/$tool" ] || {
            echo "error: $tool not found (apt-get install slurm-wlm munge)" >&2
            exit 1
        }
    done
    [ "$(id -u)" = 0 ] || { echo "error: the local cluster runs as root" >&2; exit 1; }
    mkdir -p "$dir"/{state,spool,log}
    dir="$(cd "$dir" && pwd)"
    local host cpus mem
    host="$(hostname -s)"
    cpus="$(nproc)"
    mem=$(( $(awk '/MemTotal/ { print int($2 / 1024) }' /proc/meminfo) * 9 / 10 ))
    sed -e "s|@HOST@|$host|g" -e "s|@CPUS@|$cpus|g" -e "s|@MEM@|$mem|g" -e "s|@DIR@|$dir|g" \
        "$here/slurm.conf.in" >"$dir/slurm.conf"
    if ! pgrep -x munged >/dev/null; then
        mkdir -p /run/munge
        chown munge:munge /run/munge
        runuser -u munge -- /usr/sbin/munged
        touch "$dir/started-munged"
    fi
    export SLURM_CONF="$dir/slurm.conf"
    /usr/sbin/slurmctld -D -f "$SLURM_CONF" >"$dir/log/slurmctld.out" 2>&1 &
    echo $! >"$dir/slurmctld.pid"
    /usr/sbin/slurmd -D -f "$SLURM_CONF" >"$dir/log/slurmd.out" 2>&1 &
    echo $! >"$dir/slurmd.pid"
    for _ in $(seq 1 100); do
        if sinfo -h -o "%t" 2>/dev/null | grep -qx "idle"; then
            echo "slurm: one-node cluster $host ($cpus CPUs) up; export SLURM_CONF=$SLURM_CONF"
            return 0
        fi
        sleep 0.2
    done
    echo "error: the node did not become idle; logs in $dir/log" >&2
    tail -5 "$dir/log/"*.log >&2 || true
    stop
    exit 1
}

stop() {
    dir="$(cd "$dir" && pwd)"
    export SLURM_CONF="$dir/slurm.conf"
    if [ -f "$dir/slurmctld.pid" ]; then
        scancel --full --quiet --user="$(id -un)" 2>/dev/null || true
        for _ in $(seq 1 50); do
            [ -z "$(squeue -h -o %i 2>/dev/null)" ] && break
            sleep 0.2
        done
    fi
    # Stopping slurmd does not stop running jobs: their steps were cancelled above.
    for d in slurmd slurmctld; do
        if [ -f "$dir/$d.pid" ]; then
            kill "$(cat "$dir/$d.pid")" 2>/dev/null || true
            rm -f "$dir/$d.pid"
        fi
    done
    if [ -f "$dir/started-munged" ]; then
        pkill -x munged || true
        rm -f "$dir/started-munged"
    fi
}

case "$cmd" in
    start) start ;;
    stop) stop ;;
    *) echo "usage: $0 start|stop DIR" >&2; exit 2 ;;
esac
