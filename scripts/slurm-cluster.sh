#!/usr/bin/env bash
# A single-node Slurm cluster on loopback, for testing `wt sweep run --slurm` for real
# (docs/references.md §6). Needs root; installs slurm-wlm and munge (apt) when missing.
#   scripts/slurm-cluster.sh start DIR   # state, spool, logs and slurm.conf under DIR; prints `export SLURM_CONF=...`
#   scripts/slurm-cluster.sh stop DIR    # stops the daemons it started (by their pid files)
set -euo pipefail
cmd="${1:?usage: slurm-cluster.sh start|stop DIR}"
dir="$(mkdir -p "${2:?usage: slurm-cluster.sh start|stop DIR}" && cd "$2" && pwd)"
conf="$dir/slurm.conf"
case "$cmd" in
start)
  [ "$(id -u)" = 0 ] || { echo "slurm-cluster.sh: needs root (munge and slurmd run as root here)" >&2; exit 1; }
  if ! command -v slurmctld > /dev/null || ! command -v munged > /dev/null; then
    apt-get update -q > /dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurm-wlm munge > /dev/null
  fi
  host="$(hostname -s)"
  mkdir -p "$dir"/{state,spool,log,munge}
  # munge: a key of our own, its socket and pid under DIR, so a machine's own munge is untouched.
  if [ ! -f "$dir/munge/munge.key" ]; then
    mungekey -c -k "$dir/munge/munge.key" -f
  fi
  chown -R munge:munge "$dir/munge" 2> /dev/null || true
  chmod 700 "$dir/munge"; chmod 400 "$dir/munge/munge.key"
  munged --force -S "$dir/munge/munge.socket" --key-file "$dir/munge/munge.key" \
    --pid-file "$dir/munge/munged.pid" --log-file "$dir/munge/munged.log" --seed-file "$dir/munge/munge.seed"
  cpus="$(nproc)"
  cat > "$conf" <<CONF
ClusterName=wt-test
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
SlurmctldPort=46817
SlurmdPort=46818
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
  export SLURM_CONF="$conf"
  slurmctld -f "$conf"
  slurmd -f "$conf"
  for _ in $(seq 100); do
    if sinfo -h -o %T 2> /dev/null | grep -q idle; then
      echo "export SLURM_CONF=$conf"
      exit 0
    fi
    sleep 0.2
  done
  echo "slurm-cluster.sh: the node did not become idle; see $dir/log" >&2
  exit 1
  ;;
stop)
  pids=()
  for pid in "$dir/slurmd.pid" "$dir/slurmctld.pid" "$dir/munge/munged.pid"; do
    [ -f "$pid" ] && pids+=("$(cat "$pid")")
  done
  for p in "${pids[@]}"; do kill "$p" 2> /dev/null || true; done
  # slurmctld saves its state as it stops: wait (10 s at most) so that the directory can go.
  for _ in $(seq 100); do
    alive=0
    for p in "${pids[@]}"; do kill -0 "$p" 2> /dev/null && alive=1; done
    [ "$alive" = 0 ] && break
    sleep 0.1
  done
  ;;
*) echo "usage: slurm-cluster.sh start|stop DIR" >&2; exit 2 ;;
esac
