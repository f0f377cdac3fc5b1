# Values out of their documented range (docs/limits.md, "Parameter ranges"), YAML that was read
# wrongly without a word (a key given twice, a second document), stack.json keys this build
# does not know, and initial poses that are not rigid. Format: README.md. {data} is the project root.
# ---------------- the disparity window (recon: check_window)
- name: values_range_near_tiny_fast
  # was SIGSEGV in zncc_row<16,16,1040>
  stack: true
  command: reconstruct {dir}/stack --out {out} --range 1e-8 1.5
  names: "--range"
  expect: ["disparities", "4112 px", "try --range 0.256 1.5"]
- name: values_range_near_tiny_reference
  # was exit 0 with n_disp = -2147483526
  stack: true
  command: reconstruct {dir}/stack --out {out} --range 1e-8 1.5 --engine reference
  names: "--range"
  expect: ["reference engine", "try --range"]
- name: values_range_near_5cm
  # was exit 1, internal error
  stack: true
  command: reconstruct {dir}/stack --out {out} --range 0.05 1.5
  names: "--range"
  expect: ["3534", "+-499 px", "try --range 0.256 1.5"]
- name: values_range_both_near
  stack: true
  command: reconstruct {dir}/stack --out {out} --range 0.05 0.1
  names: "--range"
  expect: ["No start fits with the far end 0.1 m", "try --range"]
- name: values_range_unordered
  stack: true
  command: reconstruct {dir}/stack --out {out} --range 1.5 0.45
  names: "--range"
  expect: ["NEAR < FAR"]
- name: values_range_negative
  stack: true
  command: reconstruct {dir}/stack --out {out} --range -1 1.5
  names: "--range"
  expect: ["(0, 1000000]"]
- name: values_range_far_huge
  stack: true
  command: reconstruct {dir}/stack --out {out} --range 0.45 1e300
  names: "--range"
  expect: ["1e300"]
- name: values_calib_baseline_along_z
  # the cameras look along the baseline: rectification degenerates
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1898.938528181288, 0.0, 250.3, 0.0, 1898.938528181288, 248.9, 0.0, 0.0, 1.0 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0.0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2172544151056, 0.0, 248.4, 0.0, 1901.2172544151056, 250.4, 0.0, 0.0, 1.0 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0.0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9921928968873281, 0.00039999998133333377, 0.12471204980412484, -0.0004343007484530923, 0.999999874976005, 0.00024785244451372976, -0.12471193507115297, -0.000300079971493734, 0.9921929465596997 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ 0.0, 0.0, 0.1 ]\n"
  stack: true
  command: reconstruct {dir}/stack --out {out} --calib {dir}/calib.yaml
  expect: ["'T'", "45 deg"]
- name: values_calib_baseline_along_y
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1898.938528181288, 0.0, 250.3, 0.0, 1898.938528181288, 248.9, 0.0, 0.0, 1.0 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0.0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2172544151056, 0.0, 248.4, 0.0, 1901.2172544151056, 250.4, 0.0, 0.0, 1.0 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0.0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9921928968873281, 0.00039999998133333377, 0.12471204980412484, -0.0004343007484530923, 0.999999874976005, 0.00024785244451372976, -0.12471193507115297, -0.000300079971493734, 0.9921929465596997 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.01, 0.1, 0.0 ]\n"
  stack: true
  command: reconstruct {dir}/stack --out {out} --calib {dir}/calib.yaml
  expect: ["'T'", "45 deg"]
- name: values_calib_baseline_huge
  # was SIGSEGV
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1898.938528181288, 0.0, 250.3, 0.0, 1898.938528181288, 248.9, 0.0, 0.0, 1.0 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0.0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2172544151056, 0.0, 248.4, 0.0, 1901.2172544151056, 250.4, 0.0, 0.0, 1.0 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0.0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9921928968873281, 0.00039999998133333377, 0.12471204980412484, -0.0004343007484530923, 0.999999874976005, 0.00024785244451372976, -0.12471193507115297, -0.000300079971493734, 0.9921929465596997 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -1000000.0, 0.0, 0.0 ]\n"
  stack: true
  command: reconstruct {dir}/stack --out {out} --calib {dir}/calib.yaml
  expect: ["'T'", "1e+06 m", "[0.001, 10] m"]
- name: values_calib_baseline_picometre
  # was exit 0 with 0 points
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1898.938528181288, 0.0, 250.3, 0.0, 1898.938528181288, 248.9, 0.0, 0.0, 1.0 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0.0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2172544151056, 0.0, 248.4, 0.0, 1901.2172544151056, 250.4, 0.0, 0.0, 1.0 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0.0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9921928968873281, 0.00039999998133333377, 0.12471204980412484, -0.0004343007484530923, 0.999999874976005, 0.00024785244451372976, -0.12471193507115297, -0.000300079971493734, 0.9921929465596997 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -1e-12, 0.0, 0.0 ]\n"
  stack: true
  command: reconstruct {dir}/stack --out {out} --calib {dir}/calib.yaml
  expect: ["'T'", "1e-12 m"]
- name: values_calib_mm_units
  # a calibration in millimetres
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1898.938528181288, 0.0, 250.3, 0.0, 1898.938528181288, 248.9, 0.0, 0.0, 1.0 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0.0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2172544151056, 0.0, 248.4, 0.0, 1901.2172544151056, 250.4, 0.0, 0.0, 1.0 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0.0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9921928968873281, 0.00039999998133333377, 0.12471204980412484, -0.0004343007484530923, 0.999999874976005, 0.00024785244451372976, -0.12471193507115297, -0.000300079971493734, 0.9921929465596997 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -99.8, 0.04, 6.26 ]\n"
  stack: true
  command: reconstruct {dir}/stack --out {out} --calib {dir}/calib.yaml
  expect: ["'T'", "metres"]
- name: values_stack_calib_baseline_huge
  # the stack's own calib.yaml
  stack: true
  overwrite:
    stack/calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1898.938528181288, 0.0, 250.3, 0.0, 1898.938528181288, 248.9, 0.0, 0.0, 1.0 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0.0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2172544151056, 0.0, 248.4, 0.0, 1901.2172544151056, 250.4, 0.0, 0.0, 1.0 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0.0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9921928968873281, 0.00039999998133333377, 0.12471204980412484, -0.0004343007484530923, 0.999999874976005, 0.00024785244451372976, -0.12471193507115297, -0.000300079971493734, 0.9921929465596997 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -1000000.0, 0.0, 0.0 ]\n"
  command: reconstruct {dir}/stack --out {out}
  names: "calib.yaml"
  expect: ["'T'"]
- name: values_calib_k1_huge
  # was SIGSEGV (NaN rays, then int(NaN) as the window)
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1898.938528181288, 0.0, 250.3, 0.0, 1898.938528181288, 248.9, 0.0, 0.0, 1.0 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ 1e+300, 0.05, 0.0002, -0.0001, 0.0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2172544151056, 0.0, 248.4, 0.0, 1901.2172544151056, 250.4, 0.0, 0.0, 1.0 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0.0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9921928968873281, 0.00039999998133333377, 0.12471204980412484, -0.0004343007484530923, 0.999999874976005, 0.00024785244451372976, -0.12471193507115297, -0.000300079971493734, 0.9921929465596997 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.09980400030204856, 4.1799437112251875e-05, 0.006257777282370211 ]\n"
  stack: true
  command: reconstruct {dir}/stack --out {out} --calib {dir}/calib.yaml
  expect: ["'D1'", "factor of 4"]
- name: values_calib_k1_fold
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1898.938528181288, 0.0, 250.3, 0.0, 1898.938528181288, 248.9, 0.0, 0.0, 1.0 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -5.0, 0.0, 0.0, 0.0, 0.0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2172544151056, 0.0, 248.4, 0.0, 1901.2172544151056, 250.4, 0.0, 0.0, 1.0 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0.0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9921928968873281, 0.00039999998133333377, 0.12471204980412484, -0.0004343007484530923, 0.999999874976005, 0.00024785244451372976, -0.12471193507115297, -0.000300079971493734, 0.9921929465596997 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.09980400030204856, 4.1799437112251875e-05, 0.006257777282370211 ]\n"
  stack: true
  command: reconstruct {dir}/stack --out {out} --calib {dir}/calib.yaml
  expect: ["'D1'", "monotonic"]
- name: values_calib_tangential
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1898.938528181288, 0.0, 250.3, 0.0, 1898.938528181288, 248.9, 0.0, 0.0, 1.0 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.5, 0.0, 0.0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2172544151056, 0.0, 248.4, 0.0, 1901.2172544151056, 250.4, 0.0, 0.0, 1.0 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0.0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9921928968873281, 0.00039999998133333377, 0.12471204980412484, -0.0004343007484530923, 0.999999874976005, 0.00024785244451372976, -0.12471193507115297, -0.000300079971493734, 0.9921929465596997 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.09980400030204856, 4.1799437112251875e-05, 0.006257777282370211 ]\n"
  stack: true
  command: reconstruct {dir}/stack --out {out} --calib {dir}/calib.yaml
  expect: ["'D1'", "tangential"]
- name: values_calib_aspect
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1898.9, 0.0, 250.3, 0.0, 10.0, 248.9, 0.0, 0.0, 1.0 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0.0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2172544151056, 0.0, 248.4, 0.0, 1901.2172544151056, 250.4, 0.0, 0.0, 1.0 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0.0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9921928968873281, 0.00039999998133333377, 0.12471204980412484, -0.0004343007484530923, 0.999999874976005, 0.00024785244451372976, -0.12471193507115297, -0.000300079971493734, 0.9921929465596997 ]\nT: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.09980400030204856, 4.1799437112251875e-05, 0.006257777282370211 ]\n"
  stack: true
  command: reconstruct {dir}/stack --out {out} --calib {dir}/calib.yaml
  expect: ["'K1'", "aspect"]
- name: values_rectify_alpha_negative
  # its own message said -0.5 was invalid, and it was accepted
  stack: true
  command: reconstruct {dir}/stack --out {out} --rectify-alpha -0.5
  names: "--rectify-alpha"
  expect: ["-1", "[0, 1]"]
# ---------------- command-line values
- name: values_threads_render_huge
  # crashed a TBB worker in 1 to 4 of 10 runs
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out} --threads 100000
  names: "--threads"
  expect: ["[0, 256]"]
- name: values_threads_reconstruct_negative
  stack: true
  command: reconstruct {dir}/stack --out {out} --threads -1
  names: "--threads"
  expect: ["[0, 256]"]
- name: values_threads_hex
  stack: true
  command: reconstruct {dir}/stack --out {out} --threads 0x10
  names: "--threads"
  expect: ["plain decimal"]
- name: values_threads_study
  files:
    c.yaml: "repeats: 2\n"
  command: study precision {dir}/c.yaml --out {out} --threads 257
  names: "--threads"
  expect: ["[0, 256]"]
- name: values_threads_dataset
  command: dataset {data}/scenes/datasets/default.yaml --count 1 --out {out} --threads 1000
  names: "--threads"
  expect: ["[0, 256]"]
- name: values_threads_demo
  command: demo --out {out} --threads 300
  names: "--threads"
  expect: ["[0, 256]"]
  memcap: true
- name: values_seed_negative
  # was 2^64 - 1
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out} --seed -1
  names: "--seed"
  expect: ["[0, 18446744073709551615]"]
- name: values_seed_2_64
  # was 2^64 - 1
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out} --seed 18446744073709551616
  names: "--seed"
  expect: ["18446744073709551616"]
- name: values_seed_calibrate_negative
  command: calibrate --board {data}/calib/boards/checker_9x7_10mm.yaml --render {data}/calib/prototype.yaml --out {out}/c.yaml --seed -3
  names: "--seed"
  expect: ["-3"]
  memcap: true
- name: values_min_score
  stack: true
  command: reconstruct {dir}/stack --out {out} --min-score 5
  names: "--min-score"
  expect: ["(-1, 1)"]
- name: values_median_taps
  stack: true
  command: reconstruct {dir}/stack --out {out} --median 64
  names: "--median"
  expect: ["[1, 63]"]
- name: values_max_tilt
  command: calibrate --board {data}/calib/boards/checker_9x7_10mm.yaml --render {data}/calib/prototype.yaml --out {out}/c.yaml --max-tilt 90
  names: "--max-tilt"
  expect: ["[0, 80)"]
  memcap: true
- name: values_exposure_us_zero
  stack: true
  command: "capture --source replay:{dir}/stack --out {out} --exposure-us 0"
  names: "--exposure-us"
  expect: ["[1, 1000000]"]
  memcap: true
- name: values_live_count_negative
  stack: true
  command: "live --source replay:{dir}/stack --count -1"
  names: "--count"
  expect: ["[0, 2147483647]"]
  memcap: true
- name: values_emulator_port
  command: mems-emulator --port 70000
  names: "--port"
  expect: ["[0, 65535]"]
  memcap: true
- name: values_bench_repeats_zero
  command: bench recon --repeats 0
  names: "--repeats"
  expect: ["[1, 10000]"]
  memcap: true
- name: values_jobs_zero
  files:
    c.yaml: "repeats: 2\n"
  command: study precision {dir}/c.yaml --out {out} --jobs 0
  names: "--jobs"
  expect: ["[1, 256]"]
- name: values_spacing_zero
  files:
    recon/cloud.ply: "ply\n"
    init.json: "[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.6], [0, 0, 0, 1]]"
  command: localize {dir}/recon --model {data}/scenes/models/torus.gltf --init {dir}/init.json --out {out}/pose.json --spacing-mm 0
  names: "--spacing-mm"
  expect: ["[0.1, 100]"]
- name: values_track_min_inliers
  files:
    recon/cloud.ply: "ply\n"
    init.json: "[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.6], [0, 0, 0, 1]]"
  command: track {dir}/recon --model {data}/scenes/models/torus.gltf --init {dir}/init.json --out {out}/track.csv --min-inliers 2
  names: "--min-inliers"
  expect: ["[6, 100000000]"]
- name: values_model_samples_huge
  # a 50 m^2 model at 0.1 mm would be 5e9 model points
  files:
    m.gltf: "{\"asset\": {\"version\": \"2.0\"}, \"scene\": 0, \"scenes\": [{\"nodes\": [0]}], \"nodes\": [{\"mesh\": 0}], \"meshes\": [{\"primitives\": [{\"attributes\": {\"POSITION\": 0}}]}], \"accessors\": [{\"bufferView\": 0, \"componentType\": 5126, \"count\": 3, \"type\": \"VEC3\", \"min\": [0, 0, 0], \"max\": [10, 10, 0]}], \"bufferViews\": [{\"buffer\": 0, \"byteLength\": 36}], \"buffers\": [{\"byteLength\": 36, \"uri\": \"data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAAAgQQAAAAAAAAAAAAAAAAAAIEEAAAAA\"}]}"
    init.json: "[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.6], [0, 0, 0, 1]]"
  stack: true
  command: track {dir}/stack --model {dir}/m.gltf --init {dir}/init.json --out {out}/track.csv --spacing-mm 0.1
  names: "m.gltf"
  expect: ["--spacing-mm", "5e+09 points"]
  memcap: true
# ---------------- initial poses (--init) must be rigid
- name: values_init_scaled
  # was taken as a pose
  files:
    recon/cloud.ply: "ply\n"
    init.json: "{\"scene_from_model\": [[2, 0, 0, 0], [0, 2, 0, 0], [0, 0, 2, 0.6], [0, 0, 0, 1]]}"
  command: localize {dir}/recon --model {data}/scenes/models/torus.gltf --init {dir}/init.json --out {out}/pose.json
  names: "init.json"
  expect: ["not a rotation", "det R"]
- name: values_init_mirrored
  files:
    recon/cloud.ply: "ply\n"
    init.json: "[[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.6], [0, 0, 0, 1]]"
  command: track {dir}/recon --model {data}/scenes/models/torus.gltf --init {dir}/init.json --out {out}/track.csv
  names: "init.json"
  expect: ["not a rotation"]
- name: values_init_last_row
  # the last row was never read
  files:
    recon/cloud.ply: "ply\n"
    init.json: "[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.6], [0, 0, 0.5, 1]]"
  command: localize {dir}/recon --model {data}/scenes/models/torus.gltf --init {dir}/init.json --out {out}/pose.json
  names: "init.json"
  expect: ["scene_from_model[3]", "[0, 0, 0, 1]"]
# ---------------- YAML: a key given twice, a second document, merge keys, alias cycles
- name: values_scene_key_twice_top
  # the first value won: a second models/objects with a bad type was ignored
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\nobjects: [{name: q, type: torus, size: [1, 1], material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["objects", "given twice: lines 3 and 4"]
- name: values_scene_key_twice_nested
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml, camera: nowhere.yaml}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["rig.camera", "given twice"]
- name: values_scene_key_twice_in_list
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects:\n  - name: p\n    type: plane\n    size: [1, 1]\n    material: white_plastic\n    material: mli\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["objects[0].material", "lines 7 and 8"]
- name: values_scene_second_document
  # a second document was ignored
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n---\nseed: 2\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["more than one YAML document", "line 4"]
- name: values_scene_merge_key
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [&o {name: p, type: plane, size: [1, 1], material: white_plastic}, {<<: *o, name: q}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["objects[1].<<", "merge keys"]
- name: values_scene_alias_cycle
  files:
    scene.yaml: "seed: 1\nrig: &r {camera: {data}/calib/prototype.yaml, pose: *r}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["rig.pose", "cycle"]
- name: values_study_key_twice
  # ran 2 points instead of 3
  files:
    c.yaml: "distances_m: [0.6, 1.0]\nrepeats: 2\ndistances_m: [0.5, 0.8, 1.2]\n"
  command: study precision {dir}/c.yaml --plan {out}
  expect: ["distances_m", "lines 1 and 3"]
- name: values_study_scene_key_twice
  # the study's scene, read with yaml-cpp directly before
  files:
    s.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nseed: 2\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
    c.yaml: "scene: s.yaml\nrepeats: 2\n"
  command: study precision {dir}/c.yaml --plan {out}
  names: "s.yaml"
  expect: ["seed", "given twice"]
- name: values_dataset_key_twice
  files:
    d.yaml: "models: [{type: box, size: [0.1, 0.1, 0.1]}]\nseed: 1\nmodels: [{type: torus}]\n"
  command: dataset {dir}/d.yaml --count 2 --out {out}
  expect: ["models", "lines 1 and 3"]
- name: values_material_key_twice
  files:
    materials/m.yaml: "model: lambertian\nalbedo: 0.5\nalbedo: 1.7\n"
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1, 1], material: m}]\n"
  command: render {dir}/scene.yaml --out {out}
  names: "m.yaml"
  expect: ["albedo", "given twice"]
- name: values_calib_key_twice_nested
  files:
    calib.yaml: "%YAML:1.0\n---\nimage_size: [ 500, 500 ]\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1898.938528181288, 0.0, 250.3, 0.0, 1898.938528181288, 248.9, 0.0, 0.0, 1.0 ]\nD1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.08, 0.05, 0.0002, -0.0001, 0.0 ]\nK2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1901.2172544151056, 0.0, 248.4, 0.0, 1901.2172544151056, 250.4, 0.0, 0.0, 1.0 ]\nD2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.075, 0.04, -0.0001, 0.0002, 0.0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0.9921928968873281, 0.00039999998133333377, 0.12471204980412484, -0.0004343007484530923, 0.999999874976005, 0.00024785244451372976, -0.12471193507115297, -0.000300079971493734, 0.9921929465596997 ]\nT: !!opencv-matrix\n   rows: 3\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.09980400030204856, 4.1799437112251875e-05, 0.006257777282370211 ]\n"
  stack: true
  command: reconstruct {dir}/stack --out {out} --calib {dir}/calib.yaml
  expect: ["T.rows", "given twice"]
# ---------------- stack.json: unknown keys within format_version 1, a newer version
- name: values_stack_json_unknown_top
  stack: true
  json:
    stack/stack.json: {exposure_ms: 1}
  command: reconstruct {dir}/stack --out {out}
  names: "stack.json"
  expect: ["exposure_ms", "unknown key"]
- name: values_stack_json_unknown_camera
  stack: true
  json:
    stack/stack.json: {cameras: [{name: "left", model: "m", serial: "L", gain_db: 3}, {name: "right", model: "m", serial: "R"}]}
  command: reconstruct {dir}/stack --out {out}
  names: "stack.json"
  expect: ["cameras[0].gain_db", "unknown key"]
- name: values_stack_json_unknown_frame
  stack: true
  json:
    stack/stack.json: {frames: [{index: 0, timestamp_s: 0.0, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 1, timestamp_s: 0.01, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 2, timestamp_s: 0.02, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 3, timestamp_s: 0.03, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 4, timestamp_s: 0.04, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}, exposure_us: 1000}, {index: 5, timestamp_s: 0.05, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 6, timestamp_s: 0.06, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 7, timestamp_s: 0.07, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 8, timestamp_s: 0.08, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 9, timestamp_s: 0.09, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 10, timestamp_s: 0.1, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 11, timestamp_s: 0.11, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 12, timestamp_s: 0.12, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 13, timestamp_s: 0.13, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 14, timestamp_s: 0.14, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}]}
  command: reconstruct {dir}/stack --out {out}
  names: "stack.json"
  expect: ["frames[4].exposure_us", "unknown key"]
- name: values_stack_json_unknown_projector
  stack: true
  json:
    stack/stack.json: {frames: [{index: 0, timestamp_s: 0.0, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 1, timestamp_s: 0.01, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 2, timestamp_s: 0.02, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0, amplitude: 1}}, {index: 3, timestamp_s: 0.03, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 4, timestamp_s: 0.04, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 5, timestamp_s: 0.05, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 6, timestamp_s: 0.06, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 7, timestamp_s: 0.07, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 8, timestamp_s: 0.08, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 9, timestamp_s: 0.09, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 10, timestamp_s: 0.1, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 11, timestamp_s: 0.11, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 12, timestamp_s: 0.12, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 13, timestamp_s: 0.13, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}, {index: 14, timestamp_s: 0.14, exposure_s: 0.001, projector: {tilt_rad: 0.006, piston_m: 0, frequency_cycles_per_rad: 76.5, phase_rad: 0}}]}
  command: reconstruct {dir}/stack --out {out}
  names: "stack.json"
  expect: ["frames[2].projector.amplitude", "unknown key"]
- name: values_stack_json_newer_version
  stack: true
  json:
    stack/stack.json: {format_version: 2}
  command: reconstruct {dir}/stack --out {out}
  names: "stack.json"
  expect: ["written by a newer sltwin (format_version 2; this build reads 1)"]
# ---------------- scene and camera values out of their range (docs/limits.md, Parameter ranges)
- name: values_power_huge
  # gave frames of 0 DN everywhere
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nprojector: {power_w: 1e20}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["projector.power_w", "(0, 100] W"]
- name: values_fixed_exposure_huge
  # a 1e9 s exposure was accepted
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nsensor: {fixed_exposure_s: 1e9}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["sensor.fixed_exposure_s", "max_exposure_s"]
- name: values_max_exposure_huge
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nsensor: {max_exposure_s: 100}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["sensor.max_exposure_s", "1] s"]
- name: values_capture_start_huge
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\ncapture_start_s: 1e300\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["capture_start_s", "[-1e6, 1e6] s"]
- name: values_pitch_huge
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nsensor: {pitch_um: 1e6}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["sensor.pitch_um"]
- name: values_gain_tiny
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nsensor: {gain_dn_per_e: 1e-9}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["sensor.gain_dn_per_e"]
- name: values_beam_angle_tiny
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nprojector: {beam_half_angle_deg: 1e-6}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["projector.beam_half_angle_deg"]
- name: values_separation_huge
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nprojector: {separation_per_tilt_mm: 1e9}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["projector.separation_per_tilt_mm"]
- name: values_coherence_huge
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nlaser: {coherence_length_m: 1e300}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["laser.coherence_length_m"]
- name: values_baseline_huge
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml, camera_overrides: {geometry: {baseline_m: 100}}}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["geometry.baseline_m", "[0.001, 10] m"]
- name: values_convergence_tiny
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml, camera_overrides: {geometry: {convergence_m: 1e-6}}}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["geometry.convergence_m"]
- name: values_rotation_error_huge
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml, camera_overrides: {geometry: {right_rotation_error_mrad: [1e4, 0, 0]}}}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["right_rotation_error_mrad"]
- name: values_f_number_huge
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml, camera_overrides: {lens: {f_number: 1e6}}}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["lens.f_number", "[1, 64]"]
- name: values_distortion_fold
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml, camera_overrides: {cameras: {left: {distortion: [-5, 0, 0, 0, 0]}}}}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["cameras.left.distortion", "monotonic"]
- name: values_principal_offset_huge
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml, camera_overrides: {cameras: {right: {principal_offset_px: [1e6, 0]}}}}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["cameras.right.principal_offset_px"]
- name: values_working_range_tiny
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nworking_range_m: [1e-9, 1.5]\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["working_range_m", "0.001"]
- name: values_object_size_huge
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [1e30, 1], material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["objects[0].size", "1000] m"]
- name: values_object_position_far
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: sphere, radius: 0.1, pose: {position: [0, 0, 1e300]}, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["objects[0].pose.position", "10000 m"]
- name: values_mesh_scale_tiny
  files:
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: m, type: mesh, file: {data}/scenes/models/torus.gltf, scale: 1e-300, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  expect: ["objects[0].scale"]
- name: values_gltf_normal_count
  # a NORMAL accessor with fewer entries than POSITION: refused by name, not replaced
  files:
    m.gltf: "{\"asset\": {\"version\": \"2.0\"}, \"scene\": 0, \"scenes\": [{\"nodes\": [0]}], \"nodes\": [{\"mesh\": 0}], \"meshes\": [{\"primitives\": [{\"attributes\": {\"POSITION\": 0, \"NORMAL\": 1}}]}], \"accessors\": [{\"bufferView\": 0, \"componentType\": 5126, \"count\": 3, \"type\": \"VEC3\", \"min\": [0, 0, 0], \"max\": [1, 1, 0]}, {\"bufferView\": 1, \"componentType\": 5126, \"count\": 2, \"type\": \"VEC3\"}], \"bufferViews\": [{\"buffer\": 0, \"byteOffset\": 0, \"byteLength\": 36}, {\"buffer\": 0, \"byteOffset\": 36, \"byteLength\": 24}], \"buffers\": [{\"byteLength\": 60, \"uri\": \"data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAAAAAAAAAAAAAAAIA/AAAAAAAAAAAAAIA/\"}]}"
    scene.yaml: "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: m, type: mesh, file: m.gltf, material: white_plastic}]\n"
  command: render {dir}/scene.yaml --out {out}
  names: m.gltf
  expect: [NORMAL, one per position]
# ---------------- the pattern code's unique window (recon: check_window, docs/limits.md)
- name: window_range_past_code
  # was exit 0 with 7 % gross errors on a plane at 1.3 m (a 420 px window; the code repeats at 390 px)
  stack: true
  command: reconstruct {dir}/stack --out {out} --range 0.35 1.5
  names: "--range"
  expect: ["pattern code's unique window", "spanning 420 px", "try --range 0.373 1.5", "--allow-ambiguous", "sltwin study patterns"]
- name: window_range_past_code_reference
  stack: true
  command: reconstruct {dir}/stack --out {out} --range 0.35 1.5 --engine reference
  names: "--range"
  expect: ["pattern code's unique window", "try --range 0.373 1.5"]
- name: window_live_range_past_code
  stack: true
  command: "live --source replay:{dir}/stack --range 0.3 1.5 --count 1"
  names: "--range"
  expect: ["pattern code's unique window", "try --range"]
- name: window_margin_without_detection
  stack: true
  command: reconstruct {dir}/stack --out {out} --ambiguity-margin 0.2
  names: "--ambiguity-margin"
  expect: ["--allow-ambiguous"]
- name: window_margin_zero
  stack: true
  command: reconstruct {dir}/stack --out {out} --allow-ambiguous --ambiguity-margin 0
  names: "--ambiguity-margin"
  expect: ["(0, 1]"]
- name: window_study_range_past_code
  files: {c.yaml: "overrides: {working_range_m: [0.3, 1.5]}\n"}
  command: study precision {dir}/c.yaml --quick --no-plots --out {out}
  expect: ["working_range_m", "pattern code's unique window", "try working_range_m: ["]
- name: values_normalize_unknown
  stack: true
  command: reconstruct {dir}/stack --out {out} --normalize phase
  names: normalize
  expect: ["'stack' or 'group'"]
- name: values_study_normalize_unknown
  files: {c.yaml: "normalize: bogus\n"}
  command: study precision {dir}/c.yaml --quick --no-plots --out {out}
  names: normalize
  expect: ["'stack' (one temporal mean"]
- name: values_sweep_normalize_top_level
  # a sweep takes it in the settings of the study it runs
  files: {c.yaml: "study: precision\nnormalize: group\nkeys: [{key: rig.camera_overrides.geometry.baseline_m, values: [0.08, 0.1]}]\nmetrics: [sigma_um_dark_at_0p6m]\n"}
  command: study sweep {dir}/c.yaml --quick --no-plots --out {out}
  names: normalize
