#!/usr/bin/env bash
# The cluster check (issue 51): chatemg past one machine, on the engines labs run. As root, it
# installs what is missing (Debian's slurm-wlm, munge and postgresql; the PostgreSQL driver, the
# `cluster` extra, into the venv), brings up munge, a one-node SLURM cluster (slurmctld and
# slurmd on this host, the node with the machine's CPUs, partition debug), PostgreSQL and an
# `mlflow server` on it with a local artifact root, then runs docs/mlflow.md's cluster commands
# ("On a cluster") with their faults:
#   1. the smoke sweep as SLURM CPU jobs (hydra/launcher=slurm_cpu), one job cancelled with
#      scancel while it trains a generator that has saved a checkpoint: its run ends FAILED with
#      the signal as its error, the other runs FINISHED;
#   2. the same sweep again, joined to itself: only the cancelled cell runs, in its own run,
#      which ends FINISHED; chatemg-report builds the report from the server, every cell once;
#      the generator the cancel interrupted was resumed from its checkpoint (the store's log);
#   3. one job past its timeout_min: SLURM stops it (SIGTERM), its run ends FAILED the same way;
#   4. two SLURM jobs that need the same generators, on an empty store and a seed no earlier part
#      trained: each generator trained once, the other job loading it (the store's log, .log.jsonl).
# Everything it starts it stops by process id (its own process groups), also when it fails; a
# run first stops what an earlier one left running (pid files under $STATE/run, each pid
# checked to be that service still) and starts afresh. Only loopback addresses are used.
# Progress goes to stderr, the findings as one JSON line to stdout, then one closing line.
#
#   make cluster-check                       # CI runs it (.ci/run); ~15 min on 2 cores
#   CLUSTER_STATE=/tmp/c bash benchmarks/cluster_check.sh
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$PWD
VENV=${VENV:-$REPO/.venv}
STATE=${CLUSTER_STATE:-$REPO/.cluster}  # services' data and logs, the sweeps' folders
BENCH_TIMEOUT=${BENCH_TIMEOUT:-1800}    # the most one chatemg-bench command may take (s)
SECONDS=0
PASSED=0

say() { printf '[cluster-check %4ss] %s\n' "$SECONDS" "$*" >&2; }
fail() {
  say "FAILED: $*"
  printf 'cluster check: %s passed, 1 failed\n' "$PASSED" >&2
  exit 1
}
passed() { PASSED=$((PASSED + 1)); say "ok: $*"; }

[ "$(id -u)" = 0 ] || fail "run it as root: it installs packages and runs munged, SLURM and PostgreSQL"

# ---- install what is missing -------------------------------------------------------------
PGBIN=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1 || true)
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
  || ! command -v munged >/dev/null || [ -z "$PGBIN" ]; then
  say "installing slurm-wlm, munge and postgresql (apt)"
  # no service of theirs starts on install (Debian's policy-rc.d): the check starts its own
  placed_policy=
  if [ ! -e /usr/sbin/policy-rc.d ]; then
    printf '#!/bin/sh\nexit 101\n' > /usr/sbin/policy-rc.d && chmod +x /usr/sbin/policy-rc.d
    placed_policy=1
  fi
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
    slurm-wlm munge postgresql > /dev/null
  [ -n "$placed_policy" ] && rm -f /usr/sbin/policy-rc.d
  PGBIN=$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -1)
fi
[ -x "$VENV/bin/python" ] || make install >&2
PY="$VENV/bin/python"
export PATH="$VENV/bin:$PATH"
if ! "$PY" -c 'import psycopg' 2>/dev/null; then
  say "installing the cluster extra (the PostgreSQL driver)"
  pip install -c constraints.txt -e '.[cluster]' > /dev/null
fi

# ---- services: started in their own process groups, stopped by id -------------------------
stop() {  # <name> [signal]: the service $STATE/run/<name>.pid names, if it is still that one
  local file="$STATE/run/$1.pid" sig=${2:-TERM} pid
  [ -f "$file" ] || return 0
  pid=$(cat "$file")
  if kill -0 "$pid" 2>/dev/null && grep -qaF -- "$STATE" "/proc/$pid/cmdline" 2>/dev/null; then
    kill "-$sig" "$pid" 2>/dev/null || true
    for _ in $(seq 150); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
    kill -TERM -- "-$pid" 2>/dev/null || true  # what it started in its group
    sleep 1
    kill -KILL -- "-$pid" 2>/dev/null || true
  fi
  rm -f "$file"
}
stop_all() {
  if [ -f "$STATE/run/slurmctld.pid" ] && [ -f "$STATE/slurm/slurm.conf" ]; then
    export SLURM_CONF="$STATE/slurm/slurm.conf"  # this cluster's jobs, no other
    scancel --user=root 2>/dev/null || true
    for _ in $(seq 60); do [ -z "$(squeue -h 2>/dev/null)" ] && break; sleep 1; done
  fi
  stop mlflow
  stop slurmd
  stop slurmctld
  stop postgres INT  # PostgreSQL's fast shutdown
  stop munged
}
start() {  # <name> <command...>: in a process group of its own, its pid recorded
  local name=$1
  shift
  setsid "$@" > "$STATE/logs/$name.log" 2>&1 &
  echo $! > "$STATE/run/$name.pid"
}
wait_for() {  # <what> <seconds> <command...>
  local what=$1 limit=$2
  shift 2
  for _ in $(seq "$limit"); do "$@" > /dev/null 2>&1 && return 0; sleep 1; done
  fail "$what not up after $limit s (logs: $STATE/logs)"
}

stop_all  # what an earlier run left, if anything
rm -rf "$STATE"
mkdir -p "$STATE"/{run,logs,results,munge,slurm/ctld,slurm/d,pg/run,shared}
trap 'status=$?; stop_all; exit $status' EXIT
trap 'exit 130' INT TERM

read -r SLURMCTLD_PORT SLURMD_PORT PG_PORT PORT <<< "$("$PY" benchmarks/cluster_check.py ports 4)"

# munge: its own key and socket (a system munged, if any, is left alone)
chmod 755 "$STATE/munge"
mungekey --create --keyfile="$STATE/munge/munge.key"
start munged munged -F --socket="$STATE/munge/munge.socket" --key-file="$STATE/munge/munge.key" \
  --pid-file="$STATE/munge/munged.pid" --seed-file="$STATE/munge/munged.seed"
wait_for munge 30 bash -c "munge -n -S '$STATE/munge/munge.socket' | unmunge -S '$STATE/munge/munge.socket'"

# SLURM: one node, this host on the loopback, with the machine's CPUs; no cgroups, no
# accounting; it tracks only the processes of its own jobs
NODE=$(hostname -s)
CPUS=$(nproc)
MEMORY=$(awk '/MemTotal/ {print int($2 / 1024 * 0.8)}' /proc/meminfo)
export SLURM_CONF="$STATE/slurm/slurm.conf"
cat > "$SLURM_CONF" << EOF
ClusterName=chatemgcheck
SlurmctldHost=$NODE(127.0.0.1)
SlurmctldPort=$SLURMCTLD_PORT
SlurmdPort=$SLURMD_PORT
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$STATE/munge/munge.socket
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$STATE/slurm/ctld
SlurmdSpoolDir=$STATE/slurm/d
SlurmctldPidFile=$STATE/slurm/slurmctld.pid
SlurmdPidFile=$STATE/slurm/slurmd.pid
SlurmctldLogFile=$STATE/logs/slurmctld.file.log
SlurmdLogFile=$STATE/logs/slurmd.file.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
ReturnToService=2
KillWait=30
NodeName=$NODE NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEMORY State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
start slurmctld slurmctld -D -f "$SLURM_CONF"
start slurmd slurmd -D -f "$SLURM_CONF"
wait_for "SLURM's node" 60 bash -c '[ "$(sinfo -h -n '"$NODE"' -o %T)" = idle ]'

# PostgreSQL: a database cluster of its own, on the loopback, a password for the mlflow user
chown -R postgres:postgres "$STATE/pg"
as_postgres() { setpriv --reuid=postgres --regid=postgres --init-groups -- "$@"; }
as_postgres "$PGBIN/initdb" -D "$STATE/pg/data" --username=postgres --auth-local=peer \
  --auth-host=scram-sha-256 --encoding=UTF8 > "$STATE/logs/initdb.log"
start postgres setpriv --reuid=postgres --regid=postgres --init-groups -- "$PGBIN/postgres" \
  -D "$STATE/pg/data" -p "$PG_PORT" -c listen_addresses=127.0.0.1 \
  -c unix_socket_directories="$STATE/pg/run"
wait_for PostgreSQL 60 "$PGBIN/pg_isready" -h 127.0.0.1 -p "$PG_PORT"
PASSWORD=$("$PY" -c 'import secrets; print(secrets.token_hex(16))')
as_postgres psql -q -h "$STATE/pg/run" -p "$PG_PORT" -U postgres -v ON_ERROR_STOP=1 \
  -c "CREATE ROLE mlflow LOGIN PASSWORD '$PASSWORD'" -c "CREATE DATABASE mlflow OWNER mlflow"

# the tracking server, as docs/mlflow.md runs it; one worker (uvicorn's supervisor of several
# restarts, again and again, workers that start slower than its 5 s health check, as they do
# on a loaded 2-core machine) and no GenAI job runner (chatemg uses none)
BIND=127.0.0.1
SERVER=127.0.0.1
DB="postgresql://mlflow:$PASSWORD@127.0.0.1:$PG_PORT/mlflow"
SHARED="$STATE/shared"
export MLFLOW_WORKERS=1 MLFLOW_SERVER_ENABLE_JOB_EXECUTION=false
start mlflow mlflow server --host "$BIND" --port "$PORT" --backend-store-uri "$DB" --artifacts-destination "$SHARED/mlartifacts"
wait_for "the mlflow server" 600 curl -sf "http://$SERVER:$PORT/health"
passed "munge, SLURM (node $NODE, $CPUS CPUs, partition debug), PostgreSQL and mlflow server up"

# ---- 1. the smoke sweep on SLURM, one job cancelled mid-training ---------------------------
export MLFLOW_TRACKING_URI="http://$SERVER:$PORT" CHATEMG_STORE="$SHARED/chatemg/generators"
export MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR=false
mkdir -p "$STATE/lab"
cd "$STATE/lab"  # the login node's folder: multirun/, reports/
bench() {  # <log> <arguments...>: a chatemg-bench command, its exit status in $rc
  local out=$1
  shift
  rc=0
  timeout "$BENCH_TIMEOUT" "$@" > "$STATE/logs/$out.log" 2>&1 || rc=$?
  [ "$rc" = 124 ] && fail "$out: no end within $BENCH_TIMEOUT s ($STATE/logs/$out.log)"
  return 0
}
sweep_of() { sed -n 's/^sweep \([0-9a-f-]*\): .*/\1/p' "$STATE/logs/$1.log" | tail -1; }
show() { tail -n "${2:-25}" "$STATE/logs/$1.log" >&2; }

say "the smoke sweep on SLURM (16 jobs, 1 CPU each); a job training a generator gets scancel"
timeout "$BENCH_TIMEOUT" chatemg-bench experiment=smoke hydra/launcher=slurm_cpu hydra.launcher.partition=debug > "$STATE/logs/sweep.log" 2>&1 &
sweep_pid=$!
"$PY" "$REPO/benchmarks/cluster_check.py" cancel --store "$CHATEMG_STORE" --pid "$sweep_pid" --timeout "$BENCH_TIMEOUT" \
  > "$STATE/results/cancel.json" || { kill "$sweep_pid" 2>/dev/null; fail "no job to cancel"; }
say "cancelled $(cat "$STATE/results/cancel.json")"
rc=0
wait "$sweep_pid" || rc=$?
SWEEP=$(sweep_of sweep)
[ "$rc" = 1 ] && [ -n "$SWEEP" ] || { show sweep; fail "the sweep exited $rc, not 1 (one job failed)"; }
grep -q "^report: " "$STATE/logs/sweep.log" || { show sweep; fail "the sweep wrote no report"; }
"$PY" "$REPO/benchmarks/cluster_check.py" first --uri "$MLFLOW_TRACKING_URI" --sweep "$SWEEP" \
  --cancelled "$STATE/results/cancel.json" > "$STATE/results/first.json" || fail "first sweep"
passed "sweep $SWEEP: $(grep "^sweep $SWEEP" "$STATE/logs/sweep.log"), the cancelled run FAILED"

# ---- 2. the same sweep again, joined: the cancelled cell completed; the report --------------
say "the same sweep again (CHATEMG_JOIN_SWEEP=$SWEEP): what did not finish runs again"
bench rerun env CHATEMG_JOIN_SWEEP="$SWEEP" chatemg-bench experiment=smoke hydra/launcher=slurm_cpu hydra.launcher.partition=debug
[ "$rc" = 0 ] || { show rerun; fail "the sweep run again exited $rc"; }
bench report chatemg-report --experiment chatemg
[ "$rc" = 0 ] || { show report; fail "chatemg-report exited $rc"; }
"$PY" "$REPO/benchmarks/cluster_check.py" rerun --uri "$MLFLOW_TRACKING_URI" --sweep "$SWEEP" \
  --cancelled "$STATE/results/cancel.json" --first "$STATE/results/first.json" \
  --store "$CHATEMG_STORE" > "$STATE/results/rerun.json" || fail "the sweep run again"
[ -f "reports/$SWEEP/report.md" ] || fail "no reports/$SWEEP/report.md"
passed "sweep $SWEEP run again: $(grep "^sweep $SWEEP" "$STATE/logs/rerun.log"); report from the server"

# ---- 3. a job past its time limit -----------------------------------------------------------
say "one job past its timeout_min (1 min; no early warning signal): SLURM's SIGTERM"
bench timeout env CHATEMG_STORE="$STATE/store-timeout" chatemg-bench experiment=smoke \
  method=synthetic classifier=lda generator.train.max_steps=100000 \
  generator.train.patience=100000 hydra/launcher=slurm_cpu hydra.launcher.partition=debug \
  hydra.launcher.timeout_min=1 hydra.launcher.signal_delay_s=0
[ "$rc" = 1 ] || { show timeout; fail "the timed-out sweep exited $rc, not 1"; }
"$PY" "$REPO/benchmarks/cluster_check.py" timeout --uri "$MLFLOW_TRACKING_URI" \
  --sweep "$(sweep_of timeout)" --slurm-log "$STATE/logs/slurmctld.file.log" \
  > "$STATE/results/timeout.json" || fail "the job past its time limit"
passed "the job past its time limit was stopped by SLURM, its run FAILED"

# ---- 4. two jobs, one generator store ------------------------------------------------------
say "two SLURM jobs that need the same generators, on an empty store"
# seed 7: generators no earlier part trained, so none is in the server's registry either (an
# empty local store fetches a model the registry holds instead of training it)
bench lock env CHATEMG_STORE="$STATE/store-lock" chatemg-bench experiment=smoke seed=7 \
  method=synthetic classifier=lda,rf hydra/launcher=slurm_cpu hydra.launcher.partition=debug
[ "$rc" = 0 ] || { show lock; fail "the two-job sweep exited $rc"; }
"$PY" "$REPO/benchmarks/cluster_check.py" lock --uri "$MLFLOW_TRACKING_URI" \
  --sweep "$(sweep_of lock)" --store "$STATE/store-lock" > "$STATE/results/lock.json" \
  || fail "the store across jobs"
passed "each generator trained once by one of the two jobs (the store's log)"

# ---- the findings ---------------------------------------------------------------------------
cd "$REPO"
started=$(cat "$STATE"/run/*.pid)
stop_all
for pid in $started; do
  ! kill -0 "$pid" 2> /dev/null || fail "process $pid ($(tr '\0' ' ' < "/proc/$pid/cmdline")) still runs"
done
passed "every service stopped (processes $(echo $started))"
printf '{"wall_seconds": %s}\n' "$SECONDS" > "$STATE/results/wall.json"
"$PY" benchmarks/cluster_check.py summary "$STATE"/results/{first,rerun,timeout,lock,wall}.json
printf 'cluster check: %s passed, 0 failed\n' "$PASSED" >&2
