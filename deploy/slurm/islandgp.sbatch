#!/bin/bash
#SBATCH --job-name=islandgp
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=1
#SBATCH --cpus-per-task=8
#SBATCH --time=01:00:00
#SBATCH --output=islandgp-%j.out
# SIGTERM to this script 120 s before the time limit: it cancels the job, fetches what
# there is and stops everything in time
#SBATCH --signal=B:TERM@120
#
# One islandgp job on a Slurm allocation, from start to results:
#
#   sbatch -N 10 --cpus-per-task=5 deploy/slurm/islandgp.sbatch job.json
#
# 1. The first node of the allocation (where Slurm runs this script) starts the Zenoh
#    router and the coordinator, with Zenoh users/passwords and a REST token, and waits
#    until the coordinator's /health answers.
# 2. srun starts ONE worker per node with --slots = the CPUs Slurm gave the task
#    (--cpus-per-task): each worker runs up to that many islands at once, one CPU each.
#    One process per node rather than one per CPU: one Zenoh session and one liveliness
#    token per node instead of dozens, and Slurm's CPU binding of the task covers all
#    its islands. So a job of I islands needs nodes x cpus-per-task >= I (checked here).
# 3. It submits JOB.json, follows it (islandgp watch) and downloads the run folder
#    (islandgp fetch) into islandgp-JOBID/results (best.txt, best.json, history, ...).
# 4. On exit, on Ctrl-C, scancel or the time limit (the trap), it stops the workers, the
#    coordinator and the router, and keeps the coordinator's database in islandgp-JOBID/.
#
# Secrets: ISLANDGP_TOKEN (REST token, >= 8 characters), ISLANDGP_COORDINATOR_PASSWORD and
# ISLANDGP_WORKER_PASSWORD (the Zenoh users coordinator and worker) come from the
# environment (sbatch passes it on) or are generated for this job and written to
# islandgp-JOBID/secrets.env (mode 0600; the folder is 0700). Each process gets only its
# own secret, in its environment, never on a command line (which every user of a node can
# read with ps). The router turns on Zenoh access control: a worker cannot cancel or
# assign (README: Security).
#
# Settings (environment, all optional):
#   ISLANDGP_SLURM_BIN        the islandgp command (default: islandgp on PATH; it must be
#                             there on every node, e.g. a venv on a shared filesystem)
#   ISLANDGP_SLURM_DIR        run folder (default: $SLURM_SUBMIT_DIR/islandgp-$SLURM_JOB_ID)
#   ISLANDGP_SLURM_OUT        where the results go (default: RUN_FOLDER/results)
#   ISLANDGP_SLURM_DB_DIR     the coordinator's SQLite folder (default: node-local
#                             $TMPDIR/islandgp-JOBID, copied to the run folder at the end:
#                             SQLite's WAL does not belong on NFS or Lustre)
#   ISLANDGP_SLURM_HTTP_PORT  REST and dashboard port (8080)
#   ISLANDGP_SLURM_HTTP_HOST  address the coordinator listens on (0.0.0.0; 127.0.0.1 keeps
#                             the dashboard to the first node)
#   ISLANDGP_SLURM_ZENOH_PORT router port (7447)
#   ISLANDGP_SLURM_HEAD       address the workers use for the first node (default: its
#                             name from scontrol; give an IP of a fast network instead)
#   ISLANDGP_SLURM_SLOTS      islands per worker (default: --cpus-per-task)
#   ISLANDGP_SLURM_START_TIMEOUT  seconds to wait for the router and coordinator (120)
#
# The dashboard, from the login node: ssh -L 8080:FIRST_NODE:8080 LOGIN_NODE, then
# http://127.0.0.1:8080/ and the token from secrets.env.

set -euo pipefail

die() {
    echo "islandgp.sbatch: $*" >&2
    exit 2
}

spec=${1:-}
[[ -n $spec ]] || die "usage: sbatch [-N NODES] [--cpus-per-task=C] islandgp.sbatch JOB.json"
[[ -r $spec ]] || die "cannot read the job spec $spec"
spec=$(cd "$(dirname "$spec")" && pwd)/$(basename "$spec")

islandgp=${ISLANDGP_SLURM_BIN:-islandgp}
command -v "$islandgp" >/dev/null || die "no $islandgp command (set ISLANDGP_SLURM_BIN)"
job_id=${SLURM_JOB_ID:?not inside a Slurm allocation: SLURM_JOB_ID is unset}
run_dir=${ISLANDGP_SLURM_DIR:-${SLURM_SUBMIT_DIR:-$PWD}/islandgp-$job_id}
out_dir=${ISLANDGP_SLURM_OUT:-$run_dir/results}
keep_db_dir=${ISLANDGP_SLURM_DB_DIR:+yes}
db_dir=${ISLANDGP_SLURM_DB_DIR:-${TMPDIR:-/tmp}/islandgp-$job_id}
http_port=${ISLANDGP_SLURM_HTTP_PORT:-8080}
http_host=${ISLANDGP_SLURM_HTTP_HOST:-0.0.0.0}
zenoh_port=${ISLANDGP_SLURM_ZENOH_PORT:-7447}
start_timeout=${ISLANDGP_SLURM_START_TIMEOUT:-120}
nodes=${SLURM_JOB_NUM_NODES:-${SLURM_NNODES:-1}}
cpus=${SLURM_CPUS_PER_TASK:-${SLURM_CPUS_ON_NODE:-1}}
slots=${ISLANDGP_SLURM_SLOTS:-$cpus}

# the first node of the allocation: the batch script runs there, so do the router and the
# coordinator
mapfile -t hosts < <(scontrol show hostnames "$SLURM_JOB_NODELIST")
((${#hosts[@]})) || die "scontrol gave no host for SLURM_JOB_NODELIST=$SLURM_JOB_NODELIST"
head_node=${ISLANDGP_SLURM_HEAD:-${hosts[0]}}
if [[ -n ${SLURMD_NODENAME:-} && $SLURMD_NODENAME != "${hosts[0]}" ]]; then
    echo "islandgp.sbatch: warning: running on $SLURMD_NODENAME, not on ${hosts[0]}" >&2
fi

# a job that needs more islands than there are slots would wait queued forever
islands=$(python3 -c 'import json, sys; print(int(json.load(open(sys.argv[1])).get("islands", 5)))' \
    "$spec" 2>/dev/null) || islands=""
if [[ -n $islands ]] && ((islands > nodes * slots)); then
    die "$spec has $islands islands but $nodes node(s) x $slots slot(s) give $((nodes * slots))"
fi

# --- secrets: from the environment, or generated for this job --------------------------
umask 077
mkdir -p "$run_dir/logs" "$db_dir"
chmod 700 "$db_dir"
gen() { head -c 18 /dev/urandom | base64 | tr '+/' '-_'; }
token=${ISLANDGP_TOKEN:-}
token_from="your ISLANDGP_TOKEN"
coordinator_password=${ISLANDGP_COORDINATOR_PASSWORD:-}
worker_password=${ISLANDGP_WORKER_PASSWORD:-}
# none of them travels further by itself (srun passes the environment on to every node)
unset ISLANDGP_TOKEN ISLANDGP_COORDINATOR_PASSWORD ISLANDGP_WORKER_PASSWORD \
    ISLANDGP_PASSWORD ISLANDGP_ZENOH_USERS
generated=()
if [[ -z $token ]]; then
    token=$(gen)
    generated+=("ISLANDGP_TOKEN=$token")
    token_from=$run_dir/secrets.env
fi
if [[ -z $coordinator_password ]]; then
    coordinator_password=$(gen)
    generated+=("ISLANDGP_COORDINATOR_PASSWORD=$coordinator_password")
fi
if [[ -z $worker_password ]]; then
    worker_password=$(gen)
    generated+=("ISLANDGP_WORKER_PASSWORD=$worker_password")
fi
((${#token} >= 8)) || die "ISLANDGP_TOKEN must have at least 8 characters"
for pw in "$coordinator_password" "$worker_password"; do
    [[ $pw != *[:,]* ]] || die "a Zenoh password cannot contain ':' or ','"
done
secrets_file=$run_dir/secrets.env
if ((${#generated[@]})); then
    printf '%s\n' "${generated[@]}" >"$secrets_file"
    chmod 600 "$secrets_file"
fi

# --- shutdown on every exit ------------------------------------------------------------
router_pid="" coordinator_pid="" workers_pid="" watch_pid="" job="" fetched=""

stop() { # PID SECONDS: SIGTERM, then SIGKILL if it is still there after SECONDS
    local pid=$1 i
    [[ -n $pid ]] && kill -0 "$pid" 2>/dev/null || return 0
    kill -TERM "$pid" 2>/dev/null || true
    for ((i = 0; i < $2 * 10; i++)); do
        kill -0 "$pid" 2>/dev/null || break
        sleep 0.1
    done
    kill -KILL "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
}

cleanup() {
    local rc=$?
    trap - EXIT INT TERM
    set +e
    stop "$watch_pid" 5
    if [[ -n $job && -z $fetched ]]; then # cut short: cancel, keep what there is
        ISLANDGP_TOKEN=$token "$islandgp" cancel "$job" --url "$url" >/dev/null 2>&1
        ISLANDGP_TOKEN=$token "$islandgp" fetch "$job" --out "$out_dir" --url "$url" 2>&1
    fi
    # workers first (each island stops after its current generation), then the rest
    stop "$workers_pid" 60
    stop "$coordinator_pid" 20
    stop "$router_pid" 10
    if [[ -z $keep_db_dir && -f $db_dir/islandgp.db ]]; then
        cp -p "$db_dir"/islandgp.db* "$run_dir/" && rm -rf "$db_dir"
    fi
    echo "islandgp.sbatch: stopped (exit $rc); run folder $run_dir"
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

wait_for() { # WHAT PID COMMAND...: until COMMAND succeeds, while PID lives
    local what=$1 pid=$2 deadline=$((SECONDS + start_timeout))
    shift 2
    until "$@" 2>/dev/null; do
        kill -0 "$pid" 2>/dev/null || die "the $what exited; see $run_dir/logs/$what.log"
        ((SECONDS < deadline)) || die "no $what after $start_timeout s; see $run_dir/logs/$what.log"
        sleep 0.5
    done
}
port_open() { (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }
healthy() {
    if command -v curl >/dev/null; then
        curl -fs -o /dev/null --max-time 3 "$1"
    else
        python3 -c 'import sys, urllib.request as u; u.urlopen(sys.argv[1], timeout=3)' "$1"
    fi
}

# --- router and coordinator on this (the first) node -----------------------------------
ISLANDGP_ZENOH_USERS="coordinator:$coordinator_password,worker:$worker_password" \
    "$islandgp" router --listen "tcp/0.0.0.0:$zenoh_port" >"$run_dir/logs/router.log" 2>&1 &
router_pid=$!
wait_for router "$router_pid" port_open "$zenoh_port"

url=http://127.0.0.1:$http_port
ISLANDGP_TOKEN=$token ISLANDGP_PASSWORD=$coordinator_password \
    "$islandgp" coordinator --host "$http_host" --port "$http_port" \
    --db "$db_dir/islandgp.db" --connect "tcp/127.0.0.1:$zenoh_port" --user coordinator \
    >"$run_dir/logs/coordinator.log" 2>&1 &
coordinator_pid=$!
wait_for coordinator "$coordinator_pid" healthy "$url/health"
echo "islandgp.sbatch: coordinator up: http://$head_node:$http_port/ (token: $token_from)"

# --- one worker per node, --slots islands each ------------------------------------------
ISLANDGP_PASSWORD=$worker_password \
    srun --nodes="$nodes" --ntasks="$nodes" --ntasks-per-node=1 --cpus-per-task="$cpus" \
    --kill-on-bad-exit=0 --label \
    "$islandgp" worker --connect "tcp/$head_node:$zenoh_port" --user worker --slots "$slots" \
    >"$run_dir/logs/workers.log" 2>&1 &
workers_pid=$!
echo "islandgp.sbatch: $nodes worker(s) with $slots slot(s) each on ${hosts[*]}"

# --- the job: submit, follow, fetch -----------------------------------------------------
job=$(ISLANDGP_TOKEN=$token "$islandgp" submit "$spec" --url "$url")
echo "islandgp.sbatch: job $job submitted from $spec"
# in the background, so that a SIGTERM (scancel, the time limit) reaches the trap at once
ISLANDGP_TOKEN=$token "$islandgp" watch "$job" --url "$url" &
watch_pid=$!
status=0
wait "$watch_pid" || status=$?
watch_pid=""
ISLANDGP_TOKEN=$token "$islandgp" fetch "$job" --out "$out_dir" --url "$url"
fetched=yes
exit "$status"
