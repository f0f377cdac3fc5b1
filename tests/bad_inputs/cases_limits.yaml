# Memory, time, devices and FIFOs (docs/limits.md): each case exits 2 with the file and the key
# named, before anything is allocated for what the input claims. The memory-heavy ones run under
# memcap (4 GiB of address space, 20 s).
# devices are refused before a byte is read (they never end)
- name: limits_scene_dev_zero
  command: render /dev/zero --out {out}
  names: "/dev/zero"
  expect: ["character device, not a file"]
  memcap: true
- name: limits_scene_dev_urandom
  command: render /dev/urandom --out {out}
  names: "/dev/urandom"
  expect: ["character device, not a file"]
  memcap: true
- name: limits_camera_dev_zero
  files: {"scene.yaml": "seed: 1\nrig: {camera: /dev/zero}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: ["rig.camera", "/dev/zero", "character device"]
  memcap: true
# a material is found by name in the scene's materials/ directory
- name: limits_material_dev_zero
  files: {"scene.yaml": "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], material: x}]\n"}
  symlink: {"materials/x.yaml": "/dev/zero"}
  command: render {dir}/scene.yaml --out {out}
  expect: ["objects[0].material", "x.yaml", "character device"]
  memcap: true
- name: limits_calib_dev_zero
  stack: true
  command: reconstruct {dir}/stack --calib /dev/zero --out {out}
  names: "/dev/zero"
  expect: ["character device, not a file"]
  memcap: true
# an external glTF buffer goes through the same reader as the file
- name: limits_gltf_buffer_dev_zero
  files: {"scene.yaml": "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: m, type: mesh, file: m.gltf, material: white_plastic}]\n", "m.gltf": "{\"asset\": {\"version\": \"2.0\"}, \"buffers\": [{\"uri\": \"zero.bin\", \"byteLength\": 36}], \"bufferViews\": [{\"buffer\": 0, \"byteLength\": 36}], \"accessors\": [{\"bufferView\": 0, \"componentType\": 5126, \"count\": 3, \"type\": \"VEC3\"}], \"meshes\": [{\"primitives\": [{\"attributes\": {\"POSITION\": 0}}]}], \"nodes\": [{\"mesh\": 0}], \"scenes\": [{\"nodes\": [0]}]}"}
  symlink: {"zero.bin": "/dev/zero"}
  command: render {dir}/scene.yaml --out {out}
  names: "zero.bin"
  expect: ["character device"]
  memcap: true
# the one FIFO nobody writes to: given up after 10 s
- name: limits_scene_fifo_no_writer
  fifo: ["scene.yaml"]
  command: render {dir}/scene.yaml --out {out}
  names: "scene.yaml"
  expect: ["FIFO", "no data within 10 s"]
  memcap: true
# a FIFO is read to its end, then refused for what it holds
- name: limits_scene_fifo_fed
  feed: {"scene.yaml": "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: []\n"}
  command: render {dir}/scene.yaml --out {out}
  names: "scene.yaml"
  expect: ["objects", "at least one object"]
  memcap: true
- name: limits_scene_directory
  mkdir: ["scene.yaml"]
  command: render {dir}/scene.yaml --out {out}
  names: "scene.yaml"
  expect: ["is a directory, not a file"]
- name: limits_camera_directory
  files: {"scene.yaml": "seed: 1\nrig: {camera: cam.yaml}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  mkdir: ["cam.yaml"]
  command: render {dir}/scene.yaml --out {out}
  expect: ["rig.camera", "cam.yaml", "is a directory"]
- name: limits_material_directory
  files: {"scene.yaml": "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], material: x}]\n"}
  mkdir: ["materials/x.yaml"]
  command: render {dir}/scene.yaml --out {out}
  expect: ["objects[0].material", "x.yaml", "is a directory"]
- name: limits_mesh_directory
  files: {"scene.yaml": "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nobjects: [{name: m, type: mesh, file: m.gltf, material: white_plastic}]\n"}
  mkdir: ["m.gltf"]
  command: render {dir}/scene.yaml --out {out}
  expect: ["objects[0].file", "m.gltf", "is a directory"]
- name: limits_calib_directory
  stack: true
  mkdir: ["cal.yaml"]
  command: reconstruct {dir}/stack --calib {dir}/cal.yaml --out {out}
  names: "cal.yaml"
  expect: ["is a directory, not a file"]
# a calibration beyond its 1 MiB limit, refused from its size: the json patch expands the case's
# own aliases (80 000 strings) into a JSON file of about 2 MB
- name: limits_calib_oversized
  aliases: &b1 [aaaaaaaaaa, aaaaaaaaaa, aaaaaaaaaa, aaaaaaaaaa, aaaaaaaaaa, aaaaaaaaaa, aaaaaaaaaa, aaaaaaaaaa]
  aliases2: &b2 [*b1, *b1, *b1, *b1, *b1, *b1, *b1, *b1, *b1, *b1]
  aliases3: &b3 [*b2, *b2, *b2, *b2, *b2, *b2, *b2, *b2, *b2, *b2]
  aliases4: &b4 [*b3, *b3, *b3, *b3, *b3, *b3, *b3, *b3, *b3, *b3]
  files: {"big.yaml": "{}"}
  stack: true
  json: {"big.yaml": {a: [*b4, *b4, *b4, *b4, *b4, *b4, *b4, *b4, *b4, *b4]}}
  command: reconstruct {dir}/stack --calib {dir}/big.yaml --out {out}
  names: "big.yaml"
  expect: ["bytes, beyond the limit of 1048576 bytes", "calibration"]
# sensor.pitch_um 1e-7 once needed 12.6 GB
- name: limits_sensor_pitch_tiny
  files: {"scene.yaml": "seed: 1\nrig: {camera: {data}/calib/prototype.yaml}\nsensor: {pitch_um: 1.0e-7}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: ["sensor.pitch_um"]
  memcap: true
# pitch 1e-5 um with f/1e6 once ran for minutes
- name: limits_pitch_and_f_number
  files: {"scene.yaml": "seed: 1\nrig: {camera: {data}/calib/prototype.yaml, camera_overrides: {lens: {f_number: 1.0e6}}}\nsensor: {pitch_um: 1.0e-5}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: ["f_number"]
  memcap: true
# each value in its range, the lens PSF's FFT beyond its limit: named with a value that fits
- name: limits_psf_fft
  files: {"scene.yaml": "seed: 1\nrig: {camera: {data}/calib/prototype.yaml, camera_overrides: {lens: {f_number: 64}}}\nsensor: {pitch_um: 0.5}\nrender: {supersampling: 16}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: ["sensor.pitch_um", "FFT", "docs/limits.md", "fits"]
  memcap: true
- name: limits_supersample_grid
  files: {"scene.yaml": "seed: 1\nrig: {camera: {data}/calib/prototype.yaml, camera_overrides: {image_size: [2048, 2048]}}\nrender: {supersampling: 16}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: ["render.supersampling", "32768 x 32768", "4 or less fits"]
  memcap: true
# f/1 with 20 um pixels focused at 0.8 m: a tilted plane spans hundreds of defocus layers
- name: limits_defocus_layers
  files: {"scene.yaml": "seed: 1\nrig: {camera: {data}/calib/prototype.yaml, camera_overrides: {lens: {f_number: 1}}}\nsensor: {pitch_um: 20}\nlens: {focus_distance_m: 0.8}\nrender: {supersampling: 1}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.8], rotation_deg: [60, 0, 0]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: ["lens.f_number", "defocus layers", "fits these depths"]
  memcap: true
# a cloud claiming 1e8 vertices once took 2 GB
- name: limits_ply_vertices
  files: {"recon/cloud.ply": "ply\nformat binary_little_endian 1.0\ncomment sltwin organized point cloud\nobj_info width 10000 height 10000\nelement vertex 100000000\nproperty float x\nproperty float y\nproperty float z\nproperty float score\nproperty uchar valid\nend_header\n", "model.gltf": "{\"asset\": {\"version\": \"2.0\"}, \"buffers\": [{\"uri\": \"data:application/octet-stream;base64,AAAAAAAAAAAAAAAAzcxMPQAAAAAAAAAAAAAAAM3MTD0AAAAA\", \"byteLength\": 36}], \"bufferViews\": [{\"buffer\": 0, \"byteLength\": 36}], \"accessors\": [{\"bufferView\": 0, \"componentType\": 5126, \"count\": 3, \"type\": \"VEC3\", \"min\": [0, 0, 0], \"max\": [0.05, 0.05, 0]}], \"meshes\": [{\"primitives\": [{\"attributes\": {\"POSITION\": 0}}]}], \"nodes\": [{\"mesh\": 0}], \"scenes\": [{\"nodes\": [0]}], \"scene\": 0}", "init.json": "[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.6], [0, 0, 0, 1]]"}
  command: localize {dir}/recon --model {dir}/model.gltf --init {dir}/init.json --out {out}/pose.json
  expect: ["element vertex", "100000000 vertices is beyond the limit"]
  memcap: true
# an EXR header claiming 30000 x 30000 px once took 3.5 GB
- name: limits_exr_window
  files: {"recon/depth.exr": "\x76\x2f\x31\x01\x02\x00\x00\x00channels\0chlist\0\x13\x00\x00\x00Z\0\x02\x00\x00\x00\0\0\0\0\x01\x00\x00\x00\x01\x00\x00\x00\0compression\0compression\0\x01\x00\x00\x00\0dataWindow\0box2i\0\x10\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x2f\x75\x00\x00\x2f\x75\x00\x00displayWindow\0box2i\0\x10\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x2f\x75\x00\x00\x2f\x75\x00\x00lineOrder\0lineOrder\0\x01\x00\x00\x00\0\0", "recon/disparity.exr": "x", "recon/rectification.yaml": "x"}
  stack: true
  command: eval {dir}/recon --truth {dir}/stack
  names: "depth.exr"
  expect: ["dataWindow", "30000x30000", "docs/limits.md"]
  memcap: true
# aliases are shared, never expanded: 10^9 nodes from 500 bytes are refused at once
- name: limits_scene_alias_bomb
  files: {"scene.yaml": "seed: 1\nx_l1: &l1 [a, a, a, a, a, a, a, a, a, a]\nx_l2: &l2 [*l1, *l1, *l1, *l1, *l1, *l1, *l1, *l1, *l1, *l1]\nx_l3: &l3 [*l2, *l2, *l2, *l2, *l2, *l2, *l2, *l2, *l2, *l2]\nx_l4: &l4 [*l3, *l3, *l3, *l3, *l3, *l3, *l3, *l3, *l3, *l3]\nx_l5: &l5 [*l4, *l4, *l4, *l4, *l4, *l4, *l4, *l4, *l4, *l4]\nx_l6: &l6 [*l5, *l5, *l5, *l5, *l5, *l5, *l5, *l5, *l5, *l5]\nx_l7: &l7 [*l6, *l6, *l6, *l6, *l6, *l6, *l6, *l6, *l6, *l6]\nx_l8: &l8 [*l7, *l7, *l7, *l7, *l7, *l7, *l7, *l7, *l7, *l7]\nx_l9: &l9 [*l8, *l8, *l8, *l8, *l8, *l8, *l8, *l8, *l8, *l8]\nrig: {camera: {data}/calib/prototype.yaml, camera_overrides: {lens: {f_number: *l9}}}\nobjects: [{name: p, type: plane, size: [0.6, 0.6], pose: {position: [0, 0, 0.6]}, material: white_plastic}]\n"}
  command: render {dir}/scene.yaml --out {out}
  expect: ["f_number"]
  memcap: true
