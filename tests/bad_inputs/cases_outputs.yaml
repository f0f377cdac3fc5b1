# The output rule (docs/reliability.md, "Outputs never destroy"): what --out may replace, the
# inputs it may not touch, and the path checks made before any work. Each case leaves its
# directory, user files and inputs included, exactly as it was.
# ---------------------------------------------------------------- user files at --out
- name: outputs_render_user_dir
  mkdir: [out]
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n", out/thesis.txt: "precious\n"}
  command: render {dir}/scene.yaml --out {out}
  names: "'--out'"
  expect: [stack.json, remove or rename]
- name: outputs_render_user_file_in_stack
  stack: true
  files: {stack/notes.txt: "my notes\n", scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {dir}/stack
  names: "'--out'"
  expect: [notes.txt, does not write]
- name: outputs_render_user_file_in_truth
  stack: true
  files: {stack/truth/mine/a.txt: "x\n", scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {dir}/stack
  names: "'--out'"
  expect: [truth/mine/]
- name: outputs_render_onto_file
  files: {out: "a file, not a directory\n", scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  names: "'--out'"
  expect: [not a directory]
- name: outputs_render_onto_recon
  files: {out/recon.json: "{\"format\": \"sltwin-recon\", \"format_version\": 1}", scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  names: "'--out'"
  expect: [stack.json]
- name: outputs_render_onto_capture
  stack: true
  json: {stack/stack.json: {written_by: capture}}
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {dir}/stack
  names: "'--out'"
  expect: [captured, never replaced]
- name: outputs_render_onto_live_stack
  stack: true
  json: {stack/stack.json: {source: live, written_by: null}}
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {dir}/stack
  names: "'--out'"
  expect: [never replaced]
- name: outputs_render_out_symlink
  mkdir: [elsewhere]
  symlink: {out: elsewhere}
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  names: "'--out'"
  expect: [symbolic link]
- name: outputs_reconstruct_user_dir
  stack: true
  files: {out/data.csv: "1,2,3\n"}
  command: reconstruct {dir}/stack --out {out}
  names: "'--out'"
  expect: [recon.json]
- name: outputs_reconstruct_user_file_in_recon
  stack: true
  files: {out/recon.json: "{\"format\": \"sltwin-recon\", \"format_version\": 1}", out/cloud.ply: "ply\n", out/analysis.ipynb: "{}\n"}
  command: reconstruct {dir}/stack --out {out}
  names: "'--out'"
  expect: [analysis.ipynb]
- name: outputs_reconstruct_onto_stack
  stack: true
  files: {other/stack.json: "{\"format\": \"sltwin-stack\", \"source\": \"sim\", \"written_by\": \"render\"}"}
  command: reconstruct {dir}/stack --out {dir}/other
  names: "'--out'"
  expect: [reconstruction, recon.json]
- name: outputs_capture_onto_capture
  stack: true
  json: {stack/stack.json: {written_by: capture}}
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: capture --source sim:{dir}/scene.yaml --out {dir}/stack
  names: "'--out'"
  expect: [absent or empty]
- name: outputs_capture_onto_render
  stack: true
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: capture --source sim:{dir}/scene.yaml --out {dir}/stack
  names: "'--out'"
  expect: [captured Stack, absent or empty]
- name: outputs_live_not_empty
  stack: true
  files: {res/keep.txt: "x\n"}
  command: live --source replay:{dir}/stack --every 1 --out {dir}/res
  names: "'--out'"
  expect: [not empty, live results]
- name: outputs_localize_onto_user_file
  files:
    init.json: "{\"scene_from_model\": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.6], [0, 0, 0, 1]]}"
    recon/cloud.ply: "ply\n"
    m.gltf: "{}"
    pose.json: "{\"my\": \"results\"}"
  command: localize {dir}/recon --model {dir}/m.gltf --init {dir}/init.json --out {dir}/pose.json
  names: "'--out'"
  expect: [written_by, sltwin localize]
- name: outputs_localize_onto_dir
  # wrote posedir.tmp-* and exited 1
  mkdir: [posedir]
  files:
    init.json: "{\"scene_from_model\": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.6], [0, 0, 0, 1]]}"
    recon/cloud.ply: "ply\n"
    m.gltf: "{}"
  command: localize {dir}/recon --model {dir}/m.gltf --init {dir}/init.json --out {dir}/posedir
  names: "'--out'"
  expect: [is a directory]
- name: outputs_localize_inside_recon
  files:
    init.json: "{\"scene_from_model\": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.6], [0, 0, 0, 1]]}"
    recon/cloud.ply: "ply\n"
    m.gltf: "{}"
  command: localize {dir}/recon --model {dir}/m.gltf --init {dir}/init.json --out {dir}/recon/pose.json
  names: "'--out'"
  expect: [lies inside the input]
- name: outputs_localize_onto_init
  files:
    init.json: "{\"scene_from_model\": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.6], [0, 0, 0, 1]]}"
    recon/cloud.ply: "ply\n"
    m.gltf: "{}"
  command: localize {dir}/recon --model {dir}/m.gltf --init {dir}/init.json --out {dir}/init.json
  names: "'--out'"
  expect: [is the input]
- name: outputs_track_onto_user_csv
  stack: true
  files:
    init.json: "{\"scene_from_model\": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.6], [0, 0, 0, 1]]}"
    m.gltf: "{}"
    track.csv: "time,value\n1,2\n"
  command: track {dir}/stack --model {dir}/m.gltf --init {dir}/init.json --out {dir}/track.csv
  names: "'--out'"
  expect: [track.csv header]
- name: outputs_track_summary_foreign
  stack: true
  files:
    init.json: "{\"scene_from_model\": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.6], [0, 0, 0, 1]]}"
    m.gltf: "{}"
    track.json: "{\"mine\": 1}"
  command: track {dir}/stack --model {dir}/m.gltf --init {dir}/init.json --out {dir}/track.csv
  names: "track.json"
  expect: [summary beside it, written_by]
- name: outputs_track_json_name
  stack: true
  files:
    init.json: "{\"scene_from_model\": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.6], [0, 0, 0, 1]]}"
    m.gltf: "{}"
  command: track {dir}/stack --model {dir}/m.gltf --init {dir}/init.json --out {dir}/track.json
  names: "'--out'"
  expect: [NAME.csv]
- name: outputs_calibrate_onto_foreign_calibration
  files: {cal.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\n"}
  command: calibrate --render {data}/calib/prototype.yaml --board {data}/calib/boards/checker_9x7_10mm.yaml --views 5 --out {dir}/cal.yaml
  names: "'--out'"
  expect: [written by sltwin calibrate]
- name: outputs_calibrate_report_foreign
  files: {calib_report.json: "{\"my\": \"report\"}"}
  command: calibrate --render {data}/calib/prototype.yaml --board {data}/calib/boards/checker_9x7_10mm.yaml --views 5 --out {dir}/cal.yaml
  names: "calib_report.json"
  expect: [written_by]
- name: outputs_calibrate_images_foreign
  files: {calib_images/left/a.png: "not a png"}
  command: calibrate --render {data}/calib/prototype.yaml --board {data}/calib/boards/checker_9x7_10mm.yaml --views 5 --out {dir}/cal.yaml
  names: "calib_images"
  expect: [poses.json]
- name: outputs_calibrate_inside_images
  files: {imgs/left/a.png: "x", imgs/right/a.png: "x"}
  command: calibrate {dir}/imgs --board {data}/calib/boards/checker_9x7_10mm.yaml --out {dir}/imgs/cal.yaml
  names: "'--out'"
  expect: [lies inside the input]
- name: outputs_study_foreign_dir
  files: {out/results.xlsx: "x"}
  command: study precision {data}/scenes/studies/precision.yaml --quick --no-plots --out {out}
  names: "'--out'"
  expect: [plan.json]
- name: outputs_study_dataset_plan
  files: {out/plan.json: "{\"kind\": \"dataset\", \"points\": []}"}
  command: study precision {data}/scenes/studies/precision.yaml --quick --no-plots --out {out}
  names: "'--out'"
  expect: ["kind: study"]
- name: outputs_study_other_study
  files: {out/plan.json: "{\"kind\": \"study\", \"study\": \"motion\", \"points\": []}"}
  command: study precision {data}/scenes/studies/precision.yaml --quick --no-plots --out {out}
  names: "'--out'"
  expect: [motion study]
- name: outputs_study_plan_foreign
  files: {out/todo.txt: "x"}
  command: study precision {data}/scenes/studies/precision.yaml --quick --plan {out}
  names: "'--plan'"
  expect: [plan.json]
- name: outputs_study_config_inside_out
  files: {out/study.yaml: "distances_m: [0.6]\nsun_distances_m: [0.6]\nrepeats: 2\n"}
  command: study precision {out}/study.yaml --no-plots --out {out}
  names: "'--out'"
  expect: [contains the input]
- name: outputs_dataset_foreign_dir
  files: {out/photo.jpg: "x"}
  command: dataset {data}/scenes/datasets/default.yaml --quick --count 1 --out {out}
  names: "'--out'"
  expect: [a dataset, plan.json]
- name: outputs_dataset_plan_into_study
  files: {out/plan.json: "{\"kind\": \"study\", \"study\": \"precision\", \"points\": []}"}
  command: dataset {data}/scenes/datasets/default.yaml --quick --count 1 --plan {out}
  names: "'--plan'"
  expect: ["kind: dataset"]
- name: outputs_fidelity_onto_study
  files:
    st/summary.json: "{\"study\": \"precision\", \"paper\": []}"
    st2/summary.json: "{\"study\": \"precision\", \"paper\": []}"
    st2/plan.json: "{\"kind\": \"study\", \"study\": \"precision\", \"points\": []}"
  command: fidelity {dir}/st --out {dir}/st2
  names: "'--out'"
  expect: [fidelity report, fidelity.json]
- name: outputs_fidelity_onto_its_input
  files: {st/summary.json: "{\"study\": \"precision\", \"paper\": []}"}
  command: fidelity {dir}/st --out {dir}/st
  names: "'--out'"
  expect: [is the input]
- name: outputs_demo_user_dir
  files: {out/paper.pdf: "x"}
  command: demo --no-calibrate --out {out}
  names: "'--out'"
  expect: [demo output, report.md]
# ---------------------------------------------------------------- an input at, around or inside --out
- name: outputs_reconstruct_onto_input
  stack: true
  command: reconstruct {dir}/stack --out {dir}/stack
  names: "'--out'"
  expect: [is the input]
- name: outputs_reconstruct_parent_of_input
  stack: true
  command: reconstruct {dir}/stack --out {dir}
  names: "'--out'"
  expect: [contains the input]
- name: outputs_reconstruct_inside_input
  stack: true
  command: reconstruct {dir}/stack --out {dir}/stack/recon
  names: "'--out'"
  expect: [lies inside the input]
- name: outputs_reconstruct_onto_calib
  stack: true
  files: {cal/calib.yaml: "x"}
  command: reconstruct {dir}/stack --calib {dir}/cal/calib.yaml --out {dir}/cal
  names: "'--out'"
  expect: [contains the input]
- name: outputs_reconstruct_symlink_to_input
  stack: true
  symlink: {link: stack}
  command: reconstruct {dir}/stack --out {dir}/link
  names: "'--out'"
  expect: [is the input]
- name: outputs_reconstruct_through_symlinked_parent
  stack: true
  symlink: {alias: stack}
  command: reconstruct {dir}/stack --out {dir}/alias/recon
  names: "'--out'"
  expect: [lies inside the input]
- name: outputs_render_onto_scene_dir
  files: {scn/scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scn/scene.yaml --out {dir}/scn
  names: "'--out'"
  expect: [contains the input]
- name: outputs_render_onto_scene_file
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {dir}/scene.yaml
  names: "'--out'"
  expect: [is the input]
- name: outputs_render_onto_camera_dir
  # the camera definition the scene names: `render s.yaml --out calib` deleted it
  copy: {cam/prototype.yaml: "{data}/calib/prototype.yaml", cam/prototype_patterns.json: "{data}/calib/prototype_patterns.json"}
  files: {scene.yaml: "seed: 1\nrig: {camera: cam/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {dir}/cam
  names: "'--out'"
  expect: [contains the input]
- name: outputs_render_onto_material_dir
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: mine}]\n"
    materials/mine.yaml: "name: mine\nmodel: lambertian\nalbedo: 0.5\n"
  command: render {dir}/scene.yaml --out {dir}/materials
  names: "'--out'"
  expect: [contains the input]
- name: outputs_capture_inside_replay_source
  stack: true
  command: capture --source replay:{dir}/stack --out {dir}/stack/copy
  names: "'--out'"
  expect: [lies inside the input]
- name: outputs_live_onto_replay_source
  stack: true
  command: live --source replay:{dir}/stack --every 1 --out {dir}/stack
  names: "'--out'"
  expect: [is the input]
# ---------------------------------------------------------------- the path itself, before any work
- name: outputs_path_dot
  stack: true
  command: reconstruct {dir}/stack --out {dir}/.
  names: "'--out'"
  expect: [no new entry]
- name: outputs_path_dotdot
  stack: true
  command: reconstruct {dir}/stack --out {dir}/stack/..
  names: "'--out'"
  expect: [no new entry]
- name: outputs_path_empty
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out ''
  names: "'--out'"
  expect: [empty]
- name: outputs_path_newline
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: "render {dir}/scene.yaml --out '{dir}/a\nb'"
  names: "'--out'"
  expect: [control character]
- name: outputs_path_parent_is_file
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n", f: "x"}
  command: render {dir}/scene.yaml --out {dir}/f/stack
  names: "'--out'"
  expect: [is a file, not a directory]
- name: outputs_path_name_too_long
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {dir}/ssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssssss
  names: "'--out'"
  expect: [characters]
- name: outputs_path_file_below_file
  stack: true
  files: {init.json: "{\"scene_from_model\": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.6], [0, 0, 0, 1]]}", recon/cloud.ply: "ply\n", m.gltf: "{}", x: "a file\n"}
  command: localize {dir}/recon --model {dir}/m.gltf --init {dir}/init.json --out {dir}/x/pose.json
  names: "'--out'"
  expect: [is a file, not a directory]
