#!/usr/bin/env bash
# A one-node SLURM cluster on this machine, for testing the submitit_slurm launcher against a real slurmctld/slurmd.
#
#   scripts/slurm_cluster.sh start   # as root with apt: install slurm-wlm + munge if needed, configure, start, wait idle
#   scripts/slurm_cluster.sh stop    # stop the daemons this script started (by their PID files)
#   scripts/slurm_cluster.sh status  # exit 0 when the partition `debug` answers with an idle or busy node
#
# Steps and the configuration are those measured in docs/reference/slurm.md (Debian slurm-wlm 22.05). On failure it
# prints one line `slurm_cluster: <reason>` on stderr and exits 1; the full logs are in /var/log/slurm and
# $STATE/apt.log. It never overwrites a slurm.conf that it did not write.
set -uo pipefail

STATE=/run/fesrl_slurm           # PID bookkeeping: which daemons this script started
CONF=/etc/slurm/slurm.conf
MARK="# written by fesrl scripts/slurm_cluster.sh"
WAIT_S=${SLURM_CLUSTER_WAIT_S:-60}

die() { echo "slurm_cluster: $*" >&2; exit 1; }

node_state() { sinfo -h -p debug -o %T 2>/dev/null | head -n1; }

ready() { case "$(node_state)" in idle* | mix* | alloc*) return 0 ;; *) return 1 ;; esac; }

install() {
  command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v munged >/dev/null && return 0
  command -v apt-get >/dev/null || die "slurmctld is not installed and there is no apt-get to install it"
  mkdir -p "$STATE"
  echo "installing slurm-wlm and munge with apt (log: $STATE/apt.log)" >&2
  { apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends slurm-wlm munge; } \
    >"$STATE/apt.log" 2>&1 || die "apt-get install slurm-wlm munge failed (see $STATE/apt.log)"
}

configure() {
  local host cpus mem_mb
  host=$(hostname -s)
  cpus=$(nproc)
  mem_mb=$(awk '/MemTotal/ {print int($2 / 1024 * 0.8)}' /proc/meminfo)  # leave 20% to the OS
  if [[ -f $CONF ]] && ! grep -qF "$MARK" "$CONF"; then
    die "$CONF exists and was not written by this script; not touching it"
  fi
  mkdir -p /etc/slurm /var/spool/slurmd /var/spool/slurmctld /var/log/slurm
  cat >"$CONF" <<EOF
$MARK
ClusterName=local
SlurmctldHost=$host
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
ReturnToService=2
KillWait=2
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmdSpoolDir=/var/spool/slurmd
StateSaveLocation=/var/spool/slurmctld
SlurmUser=root
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
NodeName=$host CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
}

alive() { [[ -f $1 ]] && kill -0 "$(cat "$1")" 2>/dev/null; }

start_daemon() {  # name pidfile command...: start unless running; remember that we started it
  local name=$1 pidfile=$2
  shift 2
  alive "$pidfile" && return 0
  "$@" || die "$name did not start (see /var/log/slurm/$name.log)"
  for _ in $(seq 50); do alive "$pidfile" && break; sleep 0.1; done
  alive "$pidfile" || die "$name exited after starting (see /var/log/slurm/$name.log)"
  echo "$pidfile" >>"$STATE/started"
}

start() {
  ready && { echo "slurm_cluster: already up ($(node_state))"; return 0; }
  [[ $(id -u) == 0 ]] || die "needs root (to install and run slurmctld, slurmd and munged)"
  install
  mkdir -p "$STATE"
  configure
  if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    [[ -f /etc/munge/munge.key ]] || die "no /etc/munge/munge.key (the munge package creates it)"
    mkdir -p /run/munge && chown munge:munge /run/munge 2>/dev/null
    start_daemon munged /run/munge/munged.pid munged --force --log-file="$STATE/munged.log"  # a root-owned log
    munge -n | unmunge >/dev/null 2>&1 || die "munged runs but munge -n | unmunge fails"
  fi
  start_daemon slurmctld /run/slurmctld.pid slurmctld
  start_daemon slurmd /run/slurmd.pid slurmd
  for _ in $(seq "$((WAIT_S * 2))"); do
    ready && { echo "slurm_cluster: up, partition debug on $(hostname -s): $(node_state)"; return 0; }
    sleep 0.5
  done
  die "the node did not become idle within ${WAIT_S} s (state: $(node_state || true); see /var/log/slurm)"
}

stop() {
  [[ -f $STATE/started ]] || { echo "slurm_cluster: nothing started by this script"; return 0; }
  local pidfile pid
  tac "$STATE/started" | while read -r pidfile; do  # slurmd, slurmctld, then munged
    alive "$pidfile" || continue
    pid=$(cat "$pidfile")
    kill "$pid"
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -0 "$pid" 2>/dev/null && kill -9 "$pid"
    echo "slurm_cluster: stopped $(basename "$pidfile" .pid) (pid $pid)"
  done
  rm -f "$STATE/started"
}

case "${1:-}" in
  start) start ;;
  stop) stop ;;
  status) ready && echo "slurm_cluster: up ($(node_state))" || die "not up" ;;
  *) echo "usage: $0 start|stop|status" >&2; exit 2 ;;
esac
