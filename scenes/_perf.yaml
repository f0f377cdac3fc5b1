# Default demo scene: a small satellite mockup with flight materials. A launch adapter ring in
# glossy white paint, an alignment pyramid marker, and a 100 mm brushed-aluminium cube in front
# of a wrinkled MLI blanket (aluminised Kapton), turned 20 deg so that it meets the paper's
# compliance condition for MLI (surface normal more than 10 deg off the camera axis, Table II).
# Laser speckle is on.
seed: 7
rig:
  camera: ../calib/prototype.yaml
  pose: {position: [0, 0, 0], rotation_deg: [0, 0, 0]}
objects:
  - name: background
    type: plane
    size: [0.8, 0.8]
    pose: {position: [0.0, 0.0, 0.95], rotation_deg: [0, 20, 0]}   # MLI needs normals > 10 deg off the camera axis (paper, Table II)
    material: mli
  - name: adapter_ring
    type: ring
    outer_radius: 0.06
    inner_radius: 0.05
    height: 0.03
    pose: {position: [-0.03, -0.02, 0.92], rotation_deg: [8, -12, 0]}
    material: glossy_white_paint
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
    material: brushed_aluminium
render:
  supersampling: 3
  speckle: true
  interreflection_depth: 0
sun: {direction_to_sun: [0.4, -0.6, -1.0]}
