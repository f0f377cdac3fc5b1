#!/usr/bin/env bash
# Kill-safety: `render`, `study` and `dataset` are each interrupted with SIGINT and with SIGKILL
# at pseudo-random moments (a fixed seed, so a failure repeats). After every kill, whatever
# output exists under its final name must be complete (outputs are written under a temporary
# name and renamed): a Stack directory reads back whole, a study point or a dataset record
# parses. A rerun of the same command must then finish and give byte for byte what an
# uninterrupted run gives, reusing the points and samples that were complete.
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

# What must be identical to the uninterrupted run.
outputs() {
  case "$1" in
    render) (cd "$2" && find . -type f | sort) ;;
    study) echo data.csv; echo summary.json ;;
    dataset) (cd "$2" && find samples -type f | sort; echo manifest.jsonl) ;;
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

kills=0
for tool in render study dataset; do
  landed=0
  ref="$work/$tool-ref"
  start=$(date +%s%N)
  run_to_end "$tool" "$ref"
  ms=$(( ($(date +%s%N) - start) / 1000000 ))
  echo "kill_check: $tool uninterrupted in $ms ms"
  for sig in INT KILL; do
    d="$work/$tool-$sig-$kills"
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
      kills=$((kills + 1))
    done
    run_to_end "$tool" "$d" || fail "$tool: the rerun after SIG$sig failed"
    for f in $(outputs "$tool" "$ref"); do
      cmp -s "$ref/$f" "$d/$f" || fail "$tool: $f after SIG$sig and a rerun differs from the uninterrupted run"
    done
  done
  [ "$landed" -ge 2 ] || fail "$tool: only $landed of 4 signals arrived before the command finished"
  echo "kill_check: $tool: $landed of 4 signals (SIGINT, SIGKILL) interrupted it; 2 reruns, each equal to the uninterrupted run"
done
echo "kill_check: $kills kills, all outputs whole, all reruns equal"
