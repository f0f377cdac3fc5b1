# Default demo scene: a small satellite mockup. A launch adapter ring, an alignment pyramid
# marker and a 100 mm cube in front of a background panel, all Lambertian for now.
seed: 7
rig:
  camera: ../calib/prototype.yaml
  pose: {position: [0, 0, 0], rotation_deg: [0, 0, 0]}
objects:
  - name: background
    type: plane
    size: [0.8, 0.8]
    pose: {position: [0.0, 0.0, 0.95]}
    material: white_panel
  - name: adapter_ring
    type: ring
    outer_radius: 0.06
    inner_radius: 0.05
    height: 0.03
    pose: {position: [-0.03, -0.02, 0.92], rotation_deg: [8, -12, 0]}
    material: grey_plastic
  - name: pyramid_marker
    type: pyramid
    base: 0.04
    height: 0.03
    pose: {position: [0.055, -0.04, 0.94], rotation_deg: [0, 0, 20]}
    material: white_plastic
  - name: cube
    type: box
    size: [0.1, 0.1, 0.1]
    pose: {position: [0.03, 0.05, 0.78], rotation_deg: [25, 35, 10]}
    material: composite
