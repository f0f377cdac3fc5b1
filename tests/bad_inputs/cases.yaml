# The bad-input corpus: tests/bad_inputs/README.md. {data} is the project root.
# ---------------------------------------------------------------- scene YAML
- name: scene_syntax
  files: {scene.yaml: "seed: 1\nrig: {camera: [unclosed\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [malformed YAML]
- name: scene_unknown_key
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\nobjectz: []\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [objectz]
- name: scene_no_objects
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [objects]
- name: scene_seed_type
  files: {scene.yaml: "seed: many\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [seed]
- name: scene_camera_missing
  files: {scene.yaml: "seed: 1\nrig: {camera: nowhere.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [rig.camera, nowhere.yaml]
- name: scene_camera_name_too_long
  # found by fuzz_scene: std::filesystem threw "File name too long" out of the loader
  files: {scene.yaml: "seed: 1\nrig: {camera: xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [rig.camera, does not exist]
- name: scene_material_name_too_long
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [material]
- name: scene_object_type
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: torus, size: [1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [type, torus]
- name: scene_negative_size
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [-1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [size]
- name: scene_nan_position
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], pose: {position: [0, .nan, 1]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [position]
- name: scene_inf_radius
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: s, type: sphere, radius: .inf, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [radius]
- name: scene_unknown_material
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: unobtainium}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [unobtainium]
- name: scene_duplicate_names
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}, {name: p, type: plane, size: [1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [name]
- name: scene_supersampling
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {supersampling: 99}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [supersampling]
- name: scene_interreflection_depth
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nrender: {interreflection_depth: 50}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [interreflection_depth]
- name: scene_sun_zero_direction
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nsun: {direction_to_sun: [0, 0, 0]}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [direction_to_sun]
- name: scene_sun_spectrum
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nsun: {direction_to_sun: [0, 0, -1], spectrum: AM2}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [spectrum]
- name: scene_working_range
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nworking_range_m: [1.5, 0.45]\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [working_range_m]
- name: scene_sensor_key
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nsensor: {read_noize_e: 3}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [read_noize_e]
- name: scene_camera_override_bad
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml, camera_overrides: {geometry: {baseline_m: 0}}}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [rig.camera_overrides.geometry.baseline_m]
- name: scene_mesh_missing
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: m, type: mesh, file: nowhere.gltf, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [file, nowhere.gltf]
- name: scene_waypoints_time
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic, motion: {waypoints: [{t: 1, position: [0, 0, 1]}, {t: 0, position: [0, 0, 2]}]}}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [waypoints]
- name: scene_motion_key
  files: {scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic, motion: {velocity_km_h: [0, 0, 1]}}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [velocity_km_h]
- name: scene_empty_file
  files: {scene.yaml: ""}
  command: render {dir}/scene.yaml --out {out}
  expect: [empty]
# ---------------------------------------------------------------- material YAML
- name: material_unknown_model
  files: {materials/strange.yaml: "model: velvet\n", scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: strange}]\n"}
  command: render {dir}/scene.yaml --out {out}
  names: strange.yaml
  expect: [model]
- name: material_albedo_range
  files: {materials/bright.yaml: "model: lambertian\nalbedo: 1.7\n", scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: bright}]\n"}
  command: render {dir}/scene.yaml --out {out}
  names: bright.yaml
  expect: [albedo]
- name: material_syntax
  files: {materials/broken.yaml: "model: [lambertian\n", scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: broken}]\n"}
  command: render {dir}/scene.yaml --out {out}
  names: broken.yaml
  expect: [malformed YAML]
# ---------------------------------------------------------------- pattern files
- name: patterns_tilt_too_large
  files: {p.json: "{\"frames\": [{\"tilt_mrad\": 9, \"phase_deg\": 0}, {\"tilt_mrad\": 6, \"phase_deg\": 120}, {\"tilt_mrad\": 6, \"phase_deg\": 240}]}", scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nprojector: {patterns: p.json}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  names: p.json
  expect: [tilt_mrad]
- name: patterns_too_few
  files: {p.json: "{\"frames\": [{\"tilt_mrad\": 6, \"phase_deg\": 0}]}", scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nprojector: {patterns: p.json}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  names: p.json
  expect: [frames]
- name: patterns_not_json
  files: {p.json: "frames: yes", scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nprojector: {patterns: p.json}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  names: p.json
  expect: [JSON]
- name: patterns_unknown_key
  files: {p.json: "{\"frames\": [{\"tilt_mrad\": 6, \"phase_deg\": 0, \"piston\": 1}, {\"tilt_mrad\": 6, \"phase_deg\": 120}, {\"tilt_mrad\": 6, \"phase_deg\": 240}]}", scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nprojector: {patterns: p.json}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  names: p.json
  expect: [piston]
# ---------------------------------------------------------------- glTF
- name: gltf_truncated
  files: {m.gltf: "{\"asset\": {\"version\": \"2.0\"}, \"meshes\": [", scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: m, type: mesh, file: m.gltf, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  names: m.gltf
  expect: [glTF]
- name: gltf_missing_buffer
  files: {m.gltf: "{\"asset\": {\"version\": \"2.0\"}, \"scene\": 0, \"scenes\": [{\"nodes\": [0]}], \"nodes\": [{\"mesh\": 0}], \"meshes\": [{\"primitives\": [{\"attributes\": {\"POSITION\": 0}}]}], \"accessors\": [{\"bufferView\": 0, \"componentType\": 5126, \"count\": 3, \"type\": \"VEC3\"}], \"bufferViews\": [{\"buffer\": 0, \"byteLength\": 36}], \"buffers\": [{\"byteLength\": 36, \"uri\": \"gone.bin\"}]}", scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: m, type: mesh, file: m.gltf, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  names: m.gltf
  expect: [glTF]
- name: gltf_no_triangles
  files: {m.gltf: "{\"asset\": {\"version\": \"2.0\"}, \"scene\": 0, \"scenes\": [{\"nodes\": [0]}], \"nodes\": [{\"mesh\": 0}], \"meshes\": [{\"primitives\": [{\"attributes\": {\"POSITION\": 0}, \"mode\": 0}]}], \"accessors\": [{\"bufferView\": 0, \"componentType\": 5126, \"count\": 3, \"type\": \"VEC3\"}], \"bufferViews\": [{\"buffer\": 0, \"byteLength\": 36}], \"buffers\": [{\"byteLength\": 36, \"uri\": \"data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA\"}]}", scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: m, type: mesh, file: m.gltf, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  names: m.gltf
  expect: [triangle]
- name: gltf_index_out_of_range
  files: {m.gltf: "{\"asset\": {\"version\": \"2.0\"}, \"scene\": 0, \"scenes\": [{\"nodes\": [0]}], \"nodes\": [{\"mesh\": 0}], \"meshes\": [{\"primitives\": [{\"attributes\": {\"POSITION\": 0}, \"indices\": 1}]}], \"accessors\": [{\"bufferView\": 0, \"componentType\": 5126, \"count\": 3, \"type\": \"VEC3\"}, {\"bufferView\": 1, \"componentType\": 5125, \"count\": 3, \"type\": \"SCALAR\"}], \"bufferViews\": [{\"buffer\": 0, \"byteLength\": 36}, {\"buffer\": 0, \"byteOffset\": 36, \"byteLength\": 12}], \"buffers\": [{\"byteLength\": 48, \"uri\": \"data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAAAAAAAAEAAAD/////\"}]}", scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: m, type: mesh, file: m.gltf, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  names: m.gltf
  expect: [index]
# ---------------------------------------------------------------- calibration YAML
- name: calib_not_yaml
  files: {calib.yaml: "%YAML:1.0\n---\nK1: [broken\n"}
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
- name: calib_missing_K1
  files: {calib.yaml: "%YAML:1.0\n---\nimage_size: [500, 500]\n"}
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [K1]
# ---------------------------------------------------------------- Stack directories
- name: stack_missing_frame
  stack: true
  remove: [stack/left/003.png]
  command: reconstruct {dir}/stack --out {out}
  names: "003.png"
- name: stack_corrupt_png
  stack: true
  overwrite: {stack/right/002.png: "not a png"}
  command: reconstruct {dir}/stack --out {out}
  names: "002.png"
- name: stack_no_stack_json
  stack: true
  remove: [stack/stack.json]
  command: reconstruct {dir}/stack --out {out}
  names: stack.json
- name: stack_json_malformed
  stack: true
  overwrite: {stack/stack.json: "{\"format\": \"sltwin-stack\", "}
  command: reconstruct {dir}/stack --out {out}
  names: stack.json
- name: stack_json_frame_count
  stack: true
  remove: [stack/left/014.png, stack/right/014.png]
  command: reconstruct {dir}/stack --out {out}
  names: "014.png"
- name: stack_missing_dir
  command: reconstruct {dir}/nowhere --out {out}
  names: nowhere
# ---------------------------------------------------------------- study, dataset and CLI
- name: study_unknown_key
  files: {c.yaml: "repeatz: 3\n"}
  command: study precision {dir}/c.yaml --quick --out {out}
  expect: [repeatz]
- name: study_motion_direction
  files: {c.yaml: "direction: sideways\n"}
  command: study motion {dir}/c.yaml --quick --out {out}
  expect: [direction, axial or lateral]
- name: study_motion_lateral_too_far
  # checked against the rig's fields when the points are planned, before anything is rendered
  files: {c.yaml: "direction: lateral\nvelocities_cm_s: [50]\n"}
  command: study motion {dir}/c.yaml --out {out}
  expect: [captures_per_velocity, lateral]
- name: study_sweep_metric
  files: {c.yaml: "study: precision\nkeys: [{key: sensor.read_noise_e, values: [5]}]\nmetrics: [sigma_mm]\n"}
  command: study sweep {dir}/c.yaml --quick --out {out}
  expect: [sigma_mm]
- name: dataset_unknown_key
  files: {c.yaml: "models: [{type: box, size: [0.1, 0.1, 0.1]}]\nobjectz: [1, 2]\n"}
  command: dataset {dir}/c.yaml --count 2 --out {out}
  expect: [objectz]
- name: dataset_count_absurd
  files: {c.yaml: "models: [{type: box, size: [0.1, 0.1, 0.1]}]\n"}
  command: dataset {dir}/c.yaml --count 10000000 --out {out}
  names: "--count"
- name: cli_run_point_not_index
  command: study precision --run-point {dir} x1
  names: "--run-point"
- name: cli_plan_missing
  command: study precision --merge {dir}/noplan
  names: plan.json
- name: cli_unknown_option
  files: {scene.yaml: "seed: 1\n"}
  command: render {dir}/scene.yaml --out {out} --frobnicate 3
  names: frobnicate
# ---------------------------------------------------------------- calibration YAML, Stack files, rig limits and trajectories (2)
- name: calib_size_mismatch
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 640, 480 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1899.0, 0, 250.3, 0, 1899.0, 248.9, 0, 0, 1 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2, 0, 248.4, 0, 1901.2, 250.4, 0, 0, 1 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9902159962126371, 0, 0.1395431146442365, 0, 1, 0, -0.1395431146442365, 0, 0.9902159962126371 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.0993, 0, 0.0118 ]\n"
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [image_size]
- name: calib_K_wrong_size
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 2\n   cols: 2\n   dt: d\n   data: [ 1899.0, 0, 0, 1899.0 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2, 0, 248.4, 0, 1901.2, 250.4, 0, 0, 1 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9902159962126371, 0, 0.1395431146442365, 0, 1, 0, -0.1395431146442365, 0, 0.9902159962126371 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.0993, 0, 0.0118 ]\n"
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [K1, 3x3]
- name: calib_K_singular
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1899.0, 0, 250.3, 0, 1899.0, 248.9, 0, 0, 0 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2, 0, 248.4, 0, 1901.2, 250.4, 0, 0, 1 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9902159962126371, 0, 0.1395431146442365, 0, 1, 0, -0.1395431146442365, 0, 0.9902159962126371 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.0993, 0, 0.0118 ]\n"
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [K1, camera matrix]
- name: calib_K_skew
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1899.0, 3.5, 250.3, 0, 1899.0, 248.9, 0, 0, 1 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2, 0, 248.4, 0, 1901.2, 250.4, 0, 0, 1 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9902159962126371, 0, 0.1395431146442365, 0, 1, 0, -0.1395431146442365, 0, 0.9902159962126371 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.0993, 0, 0.0118 ]\n"
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [K1, skew]
- name: calib_K_negative_focal
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ -1899.0, 0, 250.3, 0, 1899.0, 248.9, 0, 0, 1 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2, 0, 248.4, 0, 1901.2, 250.4, 0, 0, 1 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9902159962126371, 0, 0.1395431146442365, 0, 1, 0, -0.1395431146442365, 0, 0.9902159962126371 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.0993, 0, 0.0118 ]\n"
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [K1, positive]
- name: calib_R_not_orthonormal
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1899.0, 0, 250.3, 0, 1899.0, 248.9, 0, 0, 1 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2, 0, 248.4, 0, 1901.2, 250.4, 0, 0, 1 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1, 0.5, 0, 0, 1, 0, 0, 0, 1 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.0993, 0, 0.0118 ]\n"
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [R, rotation]
- name: calib_R_reflection
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1899.0, 0, 250.3, 0, 1899.0, 248.9, 0, 0, 1 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2, 0, 248.4, 0, 1901.2, 250.4, 0, 0, 1 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ -1, 0, 0, 0, 1, 0, 0, 0, 1 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.0993, 0, 0.0118 ]\n"
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [R, rotation]
- name: calib_D_nan
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1899.0, 0, 250.3, 0, 1899.0, 248.9, 0, 0, 1 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, .nan, 0.0002, -0.0001, 0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2, 0, 248.4, 0, 1901.2, 250.4, 0, 0, 1 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9902159962126371, 0, 0.1395431146442365, 0, 1, 0, -0.1395431146442365, 0, 0.9902159962126371 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.0993, 0, 0.0118 ]\n"
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [D1, non-finite]
- name: calib_D_count
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1899.0, 0, 250.3, 0, 1899.0, 248.9, 0, 0, 1 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 3\n   dt: d\n   data: [ -0.08, 0.05, 0.0002 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2, 0, 248.4, 0, 1901.2, 250.4, 0, 0, 1 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9902159962126371, 0, 0.1395431146442365, 0, 1, 0, -0.1395431146442365, 0, 0.9902159962126371 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.0993, 0, 0.0118 ]\n"
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [D1, distortion]
- name: calib_T_zero
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1899.0, 0, 250.3, 0, 1899.0, 248.9, 0, 0, 1 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2, 0, 248.4, 0, 1901.2, 250.4, 0, 0, 1 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9902159962126371, 0, 0.1395431146442365, 0, 1, 0, -0.1395431146442365, 0, 0.9902159962126371 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ 0, 0, 0 ]\n"
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [T, baseline]
- name: calib_image_size_absurd
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 100000, 100000 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1899.0, 0, 250.3, 0, 1899.0, 248.9, 0, 0, 1 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2, 0, 248.4, 0, 1901.2, 250.4, 0, 0, 1 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9902159962126371, 0, 0.1395431146442365, 0, 1, 0, -0.1395431146442365, 0, 0.9902159962126371 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.0993, 0, 0.0118 ]\n"
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [image_size, limit]
- name: calib_image_size_text
  files:
    calib.yaml: "%YAML:1.0\n---\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1899.0, 0, 250.3, 0, 1899.0, 248.9, 0, 0, 1 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2, 0, 248.4, 0, 1901.2, 250.4, 0, 0, 1 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9902159962126371, 0, 0.1395431146442365, 0, 1, 0, -0.1395431146442365, 0, 0.9902159962126371 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.0993, 0, 0.0118 ]\nimage_size: wide\n"
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [image_size]
- name: stack_mixed_bit_depth
  stack: true
  image:
    stack/left/005.png: [500, 500, 8]
  command: reconstruct {dir}/stack --out {out}
  names: 005.png
  expect: [16-bit]
- name: stack_mismatched_size
  stack: true
  image:
    stack/right/004.png: [400, 500, 16]
  command: reconstruct {dir}/stack --out {out}
  names: 004.png
  expect: [image_size]
- name: stack_json_size_disagrees
  stack: true
  json:
    stack/stack.json:
      image_size: [400, 500]
  command: reconstruct {dir}/stack --out {out}
  names: 000.png
  expect: [image_size]
- name: stack_json_bit_depth_disagrees
  stack: true
  json:
    stack/stack.json: {bit_depth: 8}
  command: reconstruct {dir}/stack --out {out}
  names: 000.png
  expect: [bit_depth]
- name: stack_json_frames_absurd
  stack: true
  json:
    stack/stack.json: {frame_count: 1000000}
  command: reconstruct {dir}/stack --out {out}
  names: stack.json
  expect: [frame_count, limit]
- name: stack_json_size_absurd
  stack: true
  json:
    stack/stack.json:
      image_size: [100000, 100000]
  command: reconstruct {dir}/stack --out {out}
  names: stack.json
  expect: [image_size, limit]
- name: stack_json_count_fractional
  stack: true
  json:
    stack/stack.json: {frame_count: 14.5}
  command: reconstruct {dir}/stack --out {out}
  names: stack.json
  expect: [frame_count, integer]
- name: stack_json_frames_missing
  stack: true
  json:
    stack/stack.json: {frames: null}
  command: reconstruct {dir}/stack --out {out}
  names: stack.json
  expect: [frames]
- name: scene_image_size_absurd
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml, camera_overrides: {image_size: [100000, 100000]}}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: [image_size, limit]
- name: trajectory_single_waypoint
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic, motion: {waypoints: [{t_s: 0, position: [0, 0, 1]}]}}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: [waypoints, two]
- name: trajectory_nan_velocity
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic, motion: {velocity_m_s: [0, .nan, 0]}}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: [velocity_m_s]
- name: trajectory_waypoint_no_time
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic, motion: {waypoints: [{position: [0, 0, 1]}, {t_s: 1, position: [0, 0, 2]}]}}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: [t_s]
- name: trajectory_waypoints_with_pose
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic, pose: {position: [0, 0, 1]}, motion: {waypoints: [{t_s: 0, position: [0, 0, 1]}, {t_s: 1, position: [0, 0, 2]}]}}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: [waypoints, pose]
- name: trajectory_rig_spin
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml, motion: {angular_velocity_deg_s: [0, 0, 1e9]}}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: [angular_velocity_deg_s]
- name: trajectory_rotation_type
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic, motion: {waypoints: [{t_s: 0, rotation_deg: fast}, {t_s: 1, position: [0, 0, 2]}]}}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: [rotation_deg]
# ---------------------------------------------------------------- inputs the fuzzers failed on (tests/fuzz/seeds/*/regression-*)
- name: fuzz_scene_key_not_a_name
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml, pose: {position: [0, 0, 0], [rotation_deg]: [0, 0, 0]}}\nobjects: [{name: p, type: plane, size: [1, 1], material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: [key]
- name: fuzz_calib_matrix_huge
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1899.0, 0, 250.3, 0, 1899.0, 248.9, 0, 0, 1 ]\nD1: !!opencv-matrix\n   rows: 1000000000\n   cols: 1000\n   dt: d\n   data: [ -0.08, 0.05, 0, 0, 0 ]\n"
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [D1, size]
- name: fuzz_calib_tag_line_hang
  # found by fuzz_calibration: OpenCV's FileStorage YAML reader looped forever on a lone tag
  # line under an indented root sequence; the calibration is now read with yaml-cpp
  files:
    calib.yaml: "%YAML:1.0\n---\n [ 500, 500 ]\n!10\n--dt: d, 94 [ 500, 500 ]\n!10\n-K1: [broken\n"
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [mapping]
- name: calib_key_twice
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nimage_size: [ 640, 480 ]\n"
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [image_size, more than once]
- name: fuzz_gltf_buffer_index
  files:
    m.gltf: "{\"asset\": {\"version\": \"2.0\"}, \"scene\": 0, \"scenes\": [{\"nodes\": [0]}], \"nodes\": [{\"mesh\": 0}], \"meshes\": [{\"primitives\": [{\"attributes\": {\"POSITION\": 0}}]}], \"accessors\": [{\"bufferView\": 0, \"componentType\": 5126, \"count\": 3, \"type\": \"VEC3\"}], \"bufferViews\": [{\"buffer\": 7, \"byteLength\": 36}], \"buffers\": [{\"byteLength\": 36, \"uri\": \"data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA\"}]}"
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: m, type: mesh, file: m.gltf, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  names: m.gltf
  expect: [buffer]
- name: fuzz_gltf_node_cycle
  files:
    m.gltf: "{\"asset\": {\"version\": \"2.0\"}, \"scene\": 0, \"scenes\": [{\"nodes\": [0]}], \"nodes\": [{\"mesh\": 0, \"children\": [1]}, {\"children\": [0]}], \"meshes\": [{\"primitives\": [{\"attributes\": {\"POSITION\": 0}}]}], \"accessors\": [{\"bufferView\": 0, \"componentType\": 5126, \"count\": 3, \"type\": \"VEC3\"}], \"bufferViews\": [{\"buffer\": 0, \"byteLength\": 36}], \"buffers\": [{\"byteLength\": 36, \"uri\": \"data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA\"}]}"
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: m, type: mesh, file: m.gltf, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  names: m.gltf
  expect: [cycle]
- name: fuzz_stack_json_number_overflow
  stack: true
  overwrite:
    stack/stack.json: "{\"format\": \"sltwin-stack\", \"format_version\": 1, \"seed\": 1e400}"
  command: reconstruct {dir}/stack --out {out}
  names: stack.json
  expect: [JSON]
- name: fuzz_scene_endless_documents
  # found by fuzz_scene: yaml-cpp 0.7's YAML::LoadAll yields empty documents without end after
  # this text (a hang); the loader now asks its parser for two documents at most
  files: {scene.yaml: ", 1e9]}}\nobjeccamera: /tmp/ci/calib/prototype.yaml, motion: {angular_velocity_deg_s: [0, 0, 1e9]}}\nobjects: [{name: p, type: plane, size: [2, 1\xde], ma\x84erial: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: [YAML]
- name: fuzz_calib_endless_documents
  # found by fuzz_calibration: the same yaml-cpp loop
  files: {calib.yaml: "%YAML:1.0\n---\n [ 05\x8e0 500 ]\n!@10\n,-dt:L\xfe\xff\xff\xe7 da"}
  stack: true
  command: reconstruct {dir}/stack --calib {dir}/calib.yaml --out {out}
  expect: [YAML]
