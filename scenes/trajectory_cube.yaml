# The trajectory study's scene (paper Fig. 8): the 100 mm brushed-aluminium cube alone, turned so
# that three faces are seen (every pose axis constrained). The study places the cube and moves
# the rig; the rig has no pose here, so the study's waypoints can set it.
#   Interreflection is off: the cube alone is convex, so a reflected ray never meets the scene
# again (exact, not an approximation). Speckle is on (surface-attached; about a second more per
# capture at 1.3 m, docs/studies.md).
seed: 11
rig:
  camera: ../calib/prototype.yaml
objects:
  - name: cube
    type: box
    size: [0.1, 0.1, 0.1]
    pose: {position: [0.03, -0.02, 1.3], rotation_deg: [25, 35, 10]}
    material: brushed_aluminium
render:
  supersampling: 3
  speckle: true
  interreflection_depth: 0
