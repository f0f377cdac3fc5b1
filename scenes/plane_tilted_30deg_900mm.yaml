# A matte white plane at 900 mm turned 30 deg about the vertical: the disparity sweeps about
# 60 px across the image, so every subpixel phase is sampled many times (subpixel studies).
seed: 3
rig:
  camera: ../calib/prototype.yaml
objects:
  - name: plane
    type: plane
    size: [0.8, 0.8]
    pose: {position: [0.0, 0.0, 0.9], rotation_deg: [0, 30, 0]}
    material: white_plastic
