#!/usr/bin/env bash
# Studies and datasets through Slurm on a throwaway loopback cluster (scripts/slurm-loopback):
# a quick precision study of 8 points as an 8-task array gives the same summary.json, byte for
# byte, as the local executor; a task made to fail is reported by --status, the merge refuses,
# and --resubmit-failed completes it; a 16-sample dataset gives the local run's manifest; after
# the stop nothing of the cluster is left running.
# Usage: slurm_check.sh SLTWIN_EXE SOURCE_DIR WORK_DIR     (exit 77: skipped, not root)
set -euo pipefail
exe="$1"; src="$2"; work="$3"
if [ "$(id -u)" != 0 ]; then echo "slurm_check: skipped: the loopback cluster needs root" >&2; exit 77; fi
rm -rf "$work"; mkdir -p "$work"
# The cluster's state under /tmp: munged needs o+x on every directory above its socket, which
# the build tree may not have.
cluster=$(mktemp -d /tmp/sltwin-slurm-check.XXXXXX)
chmod 755 "$cluster"
fail() { echo "slurm_check: FAILED: $*" >&2; exit 1; }
stop_cluster() { "$src/scripts/slurm-loopback" stop "$cluster" >/dev/null 2>&1 || true; rm -rf "$cluster"; }
trap stop_cluster EXIT
eval "$("$src/scripts/slurm-loopback" start "$cluster")"
export SLURM_CONF

# Waits until no job of the cluster is queued or running (at most $1 seconds).
wait_queue() {
  local limit=$1 t=0
  while [ -n "$(squeue -h -o %i)" ]; do
    sleep 1; t=$((t + 1))
    if [ $t -ge "$limit" ]; then squeue >&2; fail "jobs still queued after ${limit} s"; fi
  done
}
# Waits until `squeue` shows only jobs pending on a dependency that can never be met.
wait_blocked() {
  local limit=$1 t=0
  while squeue -h -o '%i %r' | grep -qv 'DependencyNeverSatisfied'; do
    sleep 1; t=$((t + 1))
    [ $t -lt "$limit" ] || { squeue >&2; fail "tasks still running after ${limit} s"; }
  done
}
json() { /usr/bin/python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print(eval(sys.argv[2], {'d': d}))" "$@"; }

# 1. Precision, --quick, 8 points: Slurm against local.
cfg="$work/precision8.yaml"
cat > "$cfg" <<CFG
scene: $src/scenes/plane_600mm.yaml
quick: {distances_m: [0.5, 0.6, 0.8, 1.0, 1.2], sun_distances_m: [0.6, 1.0, 1.3], repeats: 2}
CFG
t0=$(date +%s.%N)
"$exe" -q study precision "$cfg" --quick --out "$work/local" >/dev/null 2>"$work/local.log"
t1=$(date +%s.%N)
"$exe" -q study precision "$cfg" --quick --out "$work/slurm" --executor slurm --cpus-per-task 1 > "$work/submit.json"
tasks=$(json "$work/submit.json" "d['tasks']")
[ "$tasks" -ge 8 ] || fail "only $tasks array tasks"
wait_queue 600
t2=$(date +%s.%N)
cmp "$work/local/summary.json" "$work/slurm/summary.json" || fail "summary.json differs between the local and the slurm executor"
cmp "$work/local/data.csv" "$work/slurm/data.csv" || fail "data.csv differs"
awk -v a="$t0" -v b="$t1" -v c="$t2" -v n="$tasks" 'BEGIN { printf "slurm_check: precision, %d points: local %.1f s, slurm %.1f s; summary.json identical\n", n, b - a, c - b }' >&2

# 2. A task failing on purpose: --status, the refused merge, --resubmit-failed.
mcfg="$src/scenes/studies/motion.yaml"
"$exe" -q study motion "$mcfg" --quick --out "$work/mlocal" >/dev/null 2>&1
"$exe" -q study motion "$mcfg" --quick --plan "$work/mslurm" >/dev/null 2>&1
victim=$(json "$work/mslurm/plan.json" "d['points'][1]['id']")
SLTWIN_FAIL_POINTS="$victim" "$exe" -q study motion "$mcfg" --quick --out "$work/mslurm" --executor slurm >/dev/null
wait_blocked 300
"$exe" -q study motion --status "$work/mslurm" > "$work/status.json" 2>/dev/null
[ "$(json "$work/status.json" "d['failed']")" = 1 ] || { cat "$work/status.json" >&2; fail "--status does not report the failed task"; }
[ "$(json "$work/status.json" "d['failed_points'][0]['id']")" = "$victim" ] || fail "--status names the wrong point"
set +e
"$exe" -q study motion --merge "$work/mslurm" >/dev/null 2>"$work/merge.err"
rc=$?
set -e
[ $rc = 2 ] || fail "the merge of a plan with a failed point exited $rc, not 2"
grep -q "$victim" "$work/merge.err" || fail "the refused merge does not name the failed point"
[ ! -f "$work/mslurm/summary.json" ] || fail "the refused merge wrote summary.json"
"$exe" -q study motion --resubmit-failed "$work/mslurm" --executor slurm >/dev/null
wait_queue 300
cmp "$work/mlocal/summary.json" "$work/mslurm/summary.json" || fail "the resubmitted study differs from the local run"
echo "slurm_check: failed task reported, merge refused, resubmitted and merged" >&2

# 3. A dataset of 16 through Slurm: the local run's manifest.
dcfg="$src/scenes/datasets/default.yaml"
"$exe" -q dataset "$dcfg" --quick --count 16 --out "$work/dlocal" >/dev/null 2>&1
"$exe" -q dataset "$dcfg" --quick --count 16 --out "$work/dslurm" --executor slurm >/dev/null
wait_queue 600
cmp "$work/dlocal/manifest.jsonl" "$work/dslurm/manifest.jsonl" || fail "the dataset manifest differs between local and slurm"
echo "slurm_check: dataset of 16, manifest identical" >&2

# 4. Stop: nothing of the cluster left running.
pids=""
for d in slurmd slurmctld munged; do
  [ -f "$cluster/$d.pid" ] || fail "no PID file for $d"
  pids="$pids $(cat "$cluster/$d.pid")"
done
stop_cluster
trap - EXIT
for p in $pids; do kill -0 "$p" 2>/dev/null && fail "process $p is still running after the stop"; done
if command -v ss >/dev/null && ss -ltn | grep -qE '127\.0\.0\.1:681[78]\b'; then fail "a Slurm port is still listening"; fi
echo "slurm_check: passed" >&2
