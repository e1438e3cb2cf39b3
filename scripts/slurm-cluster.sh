#!/usr/bin/env bash
# A private single-node Slurm cluster for tests, as root, on a machine without
# systemd or cgroups (Debian 12). Everything lives under one directory; every
# client command is pointed at it through SLURM_CONF.
#
#   scripts/slurm-cluster.sh install            the Debian packages (idempotent)
#   scripts/slurm-cluster.sh start DIR [CPUS]   munged, slurmctld, slurmd under DIR;
#                                                advertises CPUS cores (default 8)
#   scripts/slurm-cluster.sh stop DIR           stop them by their pid files
#   scripts/slurm-cluster.sh start-slurmd DIR   slurmd again (after a simulated node loss)
#   scripts/slurm-cluster.sh kill-node DIR      SIGKILL slurmd and every process of its jobs
#
# Then: export SLURM_CONF=DIR/slurm.conf
set -euo pipefail

PKGS="slurmctld slurmd slurm-client munge"

die() { echo "slurm-cluster: $*" >&2; exit 1; }

# Wait up to $1 s for the command after it to succeed.
wait_for() {
  local t=$1; shift
  local end=$((SECONDS + t))
  until "$@" >/dev/null 2>&1; do
    [ $SECONDS -lt $end ] || return 1
    sleep 0.5
  done
}

install_pkgs() {
  local missing=""
  for p in $PKGS; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
  [ -z "$missing" ] && return 0
  [ "$(id -u)" = 0 ] || die "installing$missing needs root"
  echo "slurm-cluster: installing$missing"
  # The packages' scripts would start munge through /etc/init.d: a temporary
  # policy-rc.d forbids it, so the only daemons are the ones started here.
  local prc=/usr/sbin/policy-rc.d had=""
  if [ -e "$prc" ]; then had=1; cp -p "$prc" "$prc.fgmcal-saved"; fi
  printf '#!/bin/sh\nexit 101\n' > "$prc"; chmod 755 "$prc"
  local rc=0
  { timeout 600 apt-get update -qq && DEBIAN_FRONTEND=noninteractive timeout 600 \
      apt-get install -y -qq --no-install-recommends $missing; } || rc=$?
  if [ -n "$had" ]; then mv -f "$prc.fgmcal-saved" "$prc"; else rm -f "$prc"; fi
  [ $rc = 0 ] || die "apt-get failed (exit $rc)"
}

pid_of() { [ -s "$1" ] && cat "$1"; }

stop_pidfile() {
  local f=$1 pid
  pid=$(pid_of "$f") || return 0
  if kill -0 "$pid" 2>/dev/null; then
    kill "$pid" 2>/dev/null || true
    for _ in $(seq 1 20); do kill -0 "$pid" 2>/dev/null || break; sleep 0.25; done
    kill -0 "$pid" 2>/dev/null && kill -9 "$pid" 2>/dev/null || true
  fi
  rm -f "$f"
}

start_slurmd() {
  local d=$1
  export SLURM_CONF=$d/slurm.conf
  slurmd -N localhost -f "$d/slurm.conf" -L "$d/log/slurmd.log"
  # Responding: idle, or still holding the jobs slurmctld thinks it runs (after a
  # simulated node loss); a state ending in * does not respond.
  wait_for 30 sh -c "sinfo -h -n localhost -o %T | grep -Eqx 'idle|mixed|allocated|completing'" \
    || { tail -n 20 "$d/log/slurmd.log" >&2 || true; die "slurmd did not come up in 30 s (state: $(sinfo -h -n localhost -o %T))"; }
}

start() {
  local d=$1 cpus=${2:-8}
  command -v slurmctld >/dev/null || die "slurmctld not installed: run '$0 install'"
  [ "$(id -u)" = 0 ] || die "the private cluster runs as root (SlurmUser=root)"
  d=$(realpath -m "$d")
  stop "$d" 2>/dev/null || true
  # Old state would recover old jobs.
  rm -rf "$d/state" "$d/spool"
  mkdir -p "$d/munge" "$d/state" "$d/spool" "$d/log" "$d/run"
  chmod 755 "$d" "$d/munge"
  [ -s "$d/munge.key" ] || mungekey -c -k "$d/munge.key"
  chmod 600 "$d/munge.key"
  munged --socket="$d/munge/socket" --key-file="$d/munge.key" \
    --pid-file="$d/run/munged.pid" --log-file="$d/log/munged.log" --seed-file="$d/munge/seed"
  wait_for 10 sh -c "munge -S '$d/munge/socket' -n | unmunge -S '$d/munge/socket'" \
    || die "munged does not answer on $d/munge/socket"
  local hw
  hw=$(slurmd -C | head -n 1 | grep -o 'RealMemory=[0-9]*')
  cat > "$d/slurm.conf" <<EOF
ClusterName=fgmcal
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$((6817 + RANDOM % 400))
SlurmdPort=$((7300 + RANDOM % 400))
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$d/munge/socket
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$d/state
SlurmdSpoolDir=$d/spool
SlurmctldPidFile=$d/run/slurmctld.pid
SlurmdPidFile=$d/run/slurmd.pid
SlurmctldLogFile=$d/log/slurmctld.log
SlurmdLogFile=$d/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$d/log/jobcomp.txt
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerParameters=batch_sched_delay=0
MinJobAge=5
SlurmdTimeout=30
ReturnToService=2
KillWait=5
MaxArraySize=10001
SlurmdParameters=config_overrides
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$cpus $hw State=UNKNOWN
PartitionName=test Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
  export SLURM_CONF=$d/slurm.conf
  slurmctld -f "$d/slurm.conf"
  wait_for 30 sh -c "scontrol ping | grep -q UP" \
    || { tail -n 20 "$d/log/slurmctld.log" >&2 || true; die "slurmctld not UP in 30 s"; }
  start_slurmd "$d"
  echo "slurm-cluster: up under $d ($cpus CPUs advertised); export SLURM_CONF=$d/slurm.conf"
}

stop() {
  local d
  d=$(realpath -m "$1")
  stop_pidfile "$d/run/slurmd.pid"
  stop_pidfile "$d/run/slurmctld.pid"
  stop_pidfile "$d/run/munged.pid"
}

# A lost node: slurmd and every process of its jobs die at once (SIGKILL).
kill_node() {
  local d pids="" p
  d=$(realpath -m "$1")
  export SLURM_CONF=$d/slurm.conf
  # The job processes (linuxproc tracks them) and the slurmstepd above each.
  for p in $(scontrol listpids 2>/dev/null | awk 'NR > 1 && $1 ~ /^[0-9]+$/ {print $1}'); do
    pids="$pids $p"
    local pp
    pp=$(awk '{print $4}' "/proc/$p/stat" 2>/dev/null || true)
    [ -n "$pp" ] && [ "$pp" != 1 ] && grep -q slurmstepd "/proc/$pp/comm" 2>/dev/null && pids="$pids $pp"
  done
  local sd
  sd=$(pid_of "$d/run/slurmd.pid") || die "no slurmd pid file under $d/run"
  kill -9 "$sd" $pids 2>/dev/null || true
  rm -f "$d/run/slurmd.pid"
  echo "slurm-cluster: killed slurmd $sd and job processes:$pids"
}

case "${1:-}" in
  install) install_pkgs ;;
  start) [ -n "${2:-}" ] || die "usage: $0 start DIR [CPUS]"; start "$2" "${3:-8}" ;;
  stop) [ -n "${2:-}" ] || die "usage: $0 stop DIR"; stop "$2" ;;
  start-slurmd) [ -n "${2:-}" ] || die "usage: $0 start-slurmd DIR"; start_slurmd "$(realpath -m "$2")" ;;
  kill-node) [ -n "${2:-}" ] || die "usage: $0 kill-node DIR"; kill_node "$2" ;;
  *) die "usage: $0 install | start DIR [CPUS] | stop DIR | start-slurmd DIR | kill-node DIR" ;;
esac
