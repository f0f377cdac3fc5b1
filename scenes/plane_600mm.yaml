# A matte white plane 600 mm in front of the camera: the precision test target. It is turned
# 5 deg about the vertical, as a real target never sits exactly fronto-parallel; the disparity
# then sweeps about 7 px across the image, through every subpixel phase.
seed: 1
rig:
  camera: ../calib/prototype.yaml
objects:
  - name: plane
    type: plane
    size: [0.6, 0.6]
    pose: {position: [0.0, 0.0, 0.6], rotation_deg: [0, 5, 0]}
    material: white_plastic
