#!/usr/bin/env bash
# The determinism matrix, through the CLI: render, reconstruct, localize (ICP) and a study,
# each run as  a = 1 thread, b = 2 threads, c = 2 threads again, d = 2 threads and another seed.
# a, b and c must be byte-identical; d must differ. Compared: every frame, stack.json and truth
# file; depth, disparity, score EXR and the PLY cloud; the pose; the study's data.csv and
# summary.json. Left out: the files that record wall times (recon.json's timings, the logs).
# Usage: determinism_check.sh SLTWIN_EXE SOURCE_DIR WORK_DIR
set -euo pipefail
exe="$1"; src="$2"; work="$3"
rm -rf "$work"; mkdir -p "$work"
fail() { echo "determinism_check: FAILED: $*" >&2; exit 1; }
cat > "$work/scene.yaml" <<YAML
seed: 11
rig: {camera: $src/calib/prototype.yaml}
render: {supersampling: 1}
objects:
  - {name: wall, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.7]}, material: white_plastic}
  - {name: bracket, type: mesh, file: $src/scenes/models/bracket.gltf, material: brushed_aluminium,
     pose: {position: [0.01, -0.005, 0.6], rotation_deg: [20, -15, 10]}}
YAML
# The bracket's true pose, perturbed by 3 mm and about 2 degrees, as the ICP start.
/usr/bin/python3 - "$work/init.json" <<'PY'
import json, math, sys
def rot(ax, ay, az):
    ax, ay, az = (math.radians(a) for a in (ax, ay, az))
    cx, sx, cy, sy, cz, sz = math.cos(ax), math.sin(ax), math.cos(ay), math.sin(ay), math.cos(az), math.sin(az)
    Rx = [[1, 0, 0], [0, cx, -sx], [0, sx, cx]]
    Ry = [[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]]
    Rz = [[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]]
    mul = lambda A, B: [[sum(A[i][k] * B[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    return mul(Rz, mul(Ry, Rx))
R = rot(21.5, -14, 11)
t = [0.013, -0.004, 0.602]
json.dump([R[0] + [t[0]], R[1] + [t[1]], R[2] + [t[2]], [0, 0, 0, 1]], open(sys.argv[1], "w"))
PY
printf 'distances_m: [0.6]\nsun_distances_m: [0.8]\nrepeats: 2\noverrides: {render.supersampling: 1}\n' > "$work/study.yaml"
{ cat "$work/study.yaml"; echo "seed: 5"; } > "$work/study_seed.yaml"

run() {  # name threads seed study_config
  local d="$work/$1" t="$2" s="$3" cfg="$4"
  mkdir -p "$d"
  "$exe" -q render "$work/scene.yaml" --threads "$t" --seed "$s" --out "$d/stack"
  "$exe" -q reconstruct "$d/stack" --threads "$t" --out "$d/recon"
  "$exe" -q localize "$d/recon" --model "$src/scenes/models/bracket.gltf" --init "$work/init.json" \
    --threads "$t" --out "$d/pose.json"
  "$exe" -q study precision "$cfg" --no-plots --threads "$t" --out "$d/study" > /dev/null
}
run a 1 11 "$work/study.yaml"
run b 2 11 "$work/study.yaml"
run c 2 11 "$work/study.yaml"
run d 2 12 "$work/study_seed.yaml"

# What is compared, relative to each run's directory.
files() {
  (cd "$work/$1" && find stack -type f | sort
   for f in depth.exr disparity.exr disparity_raw.exr score.exr cloud.ply; do echo "recon/$f"; done
   echo pose.json; echo study/data.csv; echo study/summary.json)
}
pose_core() { /usr/bin/python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print(json.dumps(d.get('scene_from_model', d)))" "$1"; }
# JSON files name their own run's directory (provenance): that path is masked, nothing else.
same() {  # file run_x run_y
  case "$1" in
    *.json) [ "$(sed "s#$work/$2#RUN#g" "$work/$2/$1")" = "$(sed "s#$work/$3#RUN#g" "$work/$3/$1")" ] ;;
    *) cmp -s "$work/$2/$1" "$work/$3/$1" ;;
  esac
}
n=0
for f in $(files a); do
  [ -f "$work/a/$f" ] || fail "a/$f was not written"
  for r in b c; do
    same "$f" a "$r" || fail "$f differs between run a (1 thread) and run $r (2 threads)"
  done
  n=$((n + 1))
done
# Another seed: new frames, new depths, a new pose and new study data.
for f in stack/left/000.png stack/right/007.png recon/depth.exr recon/cloud.ply study/data.csv; do
  ! same "$f" a d || fail "$f is the same with another seed"
done
[ "$(pose_core "$work/a/pose.json")" != "$(pose_core "$work/d/pose.json")" ] || fail "the pose is the same with another seed"
echo "determinism_check: $n files byte-identical over 1 thread, 2 threads and a rerun; another seed changes frames, depth, cloud, pose and study data"
