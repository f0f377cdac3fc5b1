#!/usr/bin/env bash
# Kill-safety: `render`, `study` and `dataset` are each interrupted with SIGINT and with SIGKILL
# at pseudo-random moments (a fixed seed, so a failure repeats). After every kill, whatever
# output exists under its final name must be complete (outputs are written under a temporary
# name and renamed): a Stack directory reads back whole, a study point or a dataset record
# parses. A rerun of the same command must then finish and give byte for byte what an
# uninterrupted run gives, reusing the points and samples that were complete. Each run has a
# directory of its own, compared whole with `diff -r`: a temporary left beside the output or
# inside it (a SIGKILL leaves them; the rerun must sweep them) is a difference. A study's point
# files and reports carry their compute times, so for a study the tree's entries are compared,
# and data.csv and summary.json byte for byte.
# Usage: kill_check.sh SLTWIN_EXE SOURCE_DIR WORK_DIR
set -euo pipefail
exe="$1"; src="$2"; work="$3"
rm -rf "$work"; mkdir -p "$work"
fail() { echo "kill_check: FAILED: $*" >&2; exit 1; }
RANDOM=20261214
cat > "$work/scene.yaml" <<YAML
seed: 3
rig: {camera: $src/calib/prototype.yaml}
render: {supersampling: 2}
objects:
  - {name: wall, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.7]}, material: white_plastic}
  - {name: ball, type: sphere, radius: 0.04, pose: {position: [0, 0, 0.6]}, material: glossy_white_paint}
YAML
printf 'distances_m: [0.5, 0.6, 0.8]\nsun_distances_m: [0.8]\nrepeats: 2\noverrides: {render.supersampling: 1}\n' > "$work/study.yaml"

# Each command line, run as the process itself (no shell function in between), so that the
# signal reaches sltwin and its worker processes.
cmd() {
  case "$1" in
    render) echo "$exe" -q render "$work/scene.yaml" --out "$2" ;;
    study) echo "$exe" -q study precision "$work/study.yaml" --no-plots --out "$2" ;;
    dataset) echo "$exe" -q dataset "$src/scenes/datasets/default.yaml" --quick --count 5 --out "$2" ;;
  esac
}
run_to_end() { $(cmd "$1" "$2") > /dev/null; }

# The rerun's directory (the output and whatever lies beside it) against the uninterrupted one.
same_tree() {
  local tool="$1" ref="$2" got="$3"
  case "$tool" in
    study)
      diff <(cd "$ref" && find . | sort) <(cd "$got" && find . | sort) >&2 ||
        fail "study: the entries after a kill and a rerun differ from the uninterrupted run's"
      for f in out/data.csv out/summary.json; do
        cmp -s "$ref/$f" "$got/$f" || fail "study: $f after a kill and a rerun differs from the uninterrupted run"
      done ;;
    *) diff -r "$ref" "$got" >&2 || fail "$tool: the tree after a kill and a rerun differs from the uninterrupted run's (diff -r above)" ;;
  esac
}
# Whatever is under a final name after a kill must be whole.
check_partial() {
  local tool="$1" d="$2"
  case "$tool" in
    render)
      if [ -e "$d" ]; then
        "$exe" -q reconstruct "$d" --out "$work/partial_recon" > /dev/null 2>&1 ||
          fail "render: $d exists after the kill but does not read back as a Stack"
        rm -rf "$work/partial_recon"
      fi ;;
    study)
      for p in "$d"/points/*.json; do
        [ -e "$p" ] || continue
        /usr/bin/python3 -c "import json,sys; json.load(open(sys.argv[1]))" "$p" 2>/dev/null ||
          fail "study: $p exists after the kill but is not whole JSON"
      done
      [ ! -e "$d/summary.json" ] || /usr/bin/python3 -c "import json,sys; json.load(open(sys.argv[1]))" "$d/summary.json" ||
        fail "study: summary.json is not whole JSON" ;;
    dataset)
      [ ! -e "$d/manifest.jsonl" ] || /usr/bin/python3 -c "
import json, sys
for line in open(sys.argv[1]):
    json.loads(line)" "$d/manifest.jsonl" || fail "dataset: manifest.jsonl has a partial line"
      for s in "$d"/samples/*/; do
        [ -e "$s/stack.json" ] || continue
        "$exe" -q reconstruct "$s" --out "$work/partial_recon" > /dev/null 2>&1 ||
          fail "dataset: $s has a stack.json but does not read back as a Stack"
        rm -rf "$work/partial_recon"
      done ;;
  esac
}

# Temporaries as sltwin names them (NAME.tmp-HOST-PID-STAMP-N): this host's, of a process
# that has ended, are stale and swept by the next run; another host's stay.
host=$(hostname | tr -c 'A-Za-z0-9._\n' '_' | cut -c1-64)
dead=$(sh -c 'echo $$')
plant_stale() {
  local tool="$1" d="$2"
  mkdir -p "$d.tmp-$host-$dead-0-0" && echo partial > "$d.tmp-$host-$dead-0-0/stack.json"
  case "$tool" in
    study) [ -d "$d/points" ] && echo '{' > "$d/points/x.json.tmp-$host-$dead-0-1" ;;
    dataset) [ -d "$d/samples" ] && mkdir -p "$d/samples/000000.tmp-$host-$dead-0-2" ;;
  esac
  return 0
}

kills=0
for tool in render study dataset; do
  landed=0
  ref="$work/$tool-ref"
  mkdir -p "$ref"
  start=$(date +%s%N)
  run_to_end "$tool" "$ref/out"
  ms=$(( ($(date +%s%N) - start) / 1000000 ))
  echo "kill_check: $tool uninterrupted in $ms ms"
  for sig in INT KILL; do
    top="$work/$tool-$sig-$kills"
    mkdir -p "$top"
    d="$top/out"
    # Two kills into the same output directory, then the rerun.
    for round in 1 2; do
      # The first kill comes within the first half of the uninterrupted time, the second within
      # the first quarter: the rerun into the same directory resumes and has less work left,
      # so a later kill could come after it has finished.
      span=$(( ms / (round == 1 ? 2 : 4) ))
      delay=$(( 100 + (RANDOM * 32768 + RANDOM) % (span > 200 ? span - 100 : 100) ))
      # Job control: the command gets its own process group, and SIGINT is not ignored in it.
      set -m
      $(cmd "$tool" "$d") > /dev/null 2>&1 &
      pid=$!
      set +m
      sleep "$(printf '%d.%03d' $((delay / 1000)) $((delay % 1000)))"
      kill -s "$sig" -- "-$pid" 2> /dev/null || true
      rc=0
      wait "$pid" 2> /dev/null || rc=$?
      case "$sig:$rc" in
        INT:130|KILL:137|*:0) ;;  # killed by the signal, or done before it came
        *) fail "$tool: exit status $rc after SIG$sig (expected 130, 137 or 0)" ;;
      esac
      [ "$rc" -eq 0 ] || landed=$((landed + 1))
      for i in $(seq 50); do kill -0 -- "-$pid" 2> /dev/null || break; sleep 0.1; done
      ! kill -0 -- "-$pid" 2> /dev/null || fail "$tool: a process of the killed command is still running"
      check_partial "$tool" "$d"
      [ "$sig" != KILL ] || plant_stale "$tool" "$d"
      kills=$((kills + 1))
    done
    run_to_end "$tool" "$d" || fail "$tool: the rerun after SIG$sig failed"
    same_tree "$tool" "$ref" "$top"
  done
  # Another machine's temporary beside the output (a shared file system) is left alone.
  foreign="$work/$tool-INT-$((kills - 4))/out.tmp-elsewhere.example-$dead-0-0"
  mkdir -p "$foreign"
  run_to_end "$tool" "$work/$tool-INT-$((kills - 4))/out" || fail "$tool: the run beside a foreign temporary failed"
  [ -d "$foreign" ] || fail "$tool: another host's temporary $foreign was removed"
  [ "$landed" -ge 2 ] || fail "$tool: only $landed of 4 signals arrived before the command finished"
  echo "kill_check: $tool: $landed of 4 signals (SIGINT, SIGKILL) interrupted it; 2 reruns, each equal to the uninterrupted run"
done
# Workers of --jobs die with their parent: a SIGTERM to the parent alone stops them before it
# exits (with 143), and a SIGKILL to the parent alone reaches them through PR_SET_PDEATHSIG.
for sig in TERM KILL; do
  d="$work/jobs-$sig/out"
  mkdir -p "$(dirname "$d")"
  set -m
  "$exe" -q study precision "$work/study.yaml" --no-plots --jobs 2 --out "$d" > /dev/null 2>&1 &
  pid=$!
  set +m
  for i in $(seq 100); do [ "$(pgrep -g "$pid" | wc -l)" -ge 3 ] && break; sleep 0.05; done
  [ "$(pgrep -g "$pid" | wc -l)" -ge 3 ] || fail "jobs: the workers did not start"
  kill -s "$sig" "$pid"
  rc=0
  wait "$pid" 2> /dev/null || rc=$?
  case "$sig:$rc" in
    TERM:143|KILL:137) ;;
    *) fail "jobs: exit status $rc after SIG$sig to the parent (expected $([ $sig = TERM ] && echo 143 || echo 137))" ;;
  esac
  # SIGTERM: the parent waited for its workers; SIGKILL: they get SIGTERM when it dies.
  wait_s=$([ "$sig" = TERM ] && echo 1 || echo 50)
  for i in $(seq "$wait_s"); do pgrep -g "$pid" > /dev/null || break; sleep 0.1; done
  ! pgrep -g "$pid" > /dev/null || fail "jobs: a worker outlived its parent after SIG$sig ($(pgrep -g "$pid" | tr '\n' ' '))"
  [ "$sig" = KILL ] || [ -z "$(find "$(dirname "$d")" -name '*.tmp-*')" ] || fail "jobs: temporaries left after SIGTERM"
done
echo "kill_check: --jobs workers died with their parent (SIGTERM: exit 143, no temporaries; SIGKILL: within 5 s)"
echo "kill_check: $kills kills, all outputs whole, all reruns equal"
