# sltwin dataset: randomized scenes for training and regression data. Every key is optional
# except models; paths are relative to this file. docs/dataset.md describes the outputs.
seed: 1                                  # dataset seed: sample k depends on (config, seed, k) only
camera: ../../calib/prototype.yaml       # camera definition of every sample
models:                                  # object shapes: scene-object keys without name/pose/material/motion
  - {type: mesh, file: ../models/torus.gltf}
  - {type: mesh, file: ../models/bracket.gltf, scale: 1.5}
  - {type: box, size: [0.12, 0.08, 0.1]}
  - {type: sphere, radius: 0.05}
  - {type: pyramid, base: 0.12, height: 0.08}
  - {type: ring, outer_radius: 0.06, inner_radius: 0.045, height: 0.02}
materials: [white_plastic, grey_plastic, brushed_aluminium, polished_metal, mli, glossy_white_paint,
            glossy_black_paint, black_paint, solar_panel, composite, osr]
objects: [1, 3]                          # objects per scene, uniform
distance_m: [0.5, 1.3]                   # object centre depth along the camera axis
field_fraction: 0.6                      # centres within this fraction of the half field of view
background:                              # a wall behind the objects
  probability: 0.5
  distance_m: [1.4, 1.8]
  tilt_deg: 10                           # uniform in +-tilt about x and y
  materials: [white_panel, grey_plastic]
sun:                                     # direct sunlight from behind the camera (within 45 deg of -z)
  probability: 0.3
  spectrum: [AM0, AM1.5G]
  scale: [0.3, 1.0]                      # irradiance multiplier, uniform
motion:                                  # every object moves in a moving sample
  probability: 0.1
  max_speed_m_s: 0.05                    # uniform direction, speed uniform in [0, max]
  max_angular_deg_s: 20
# supersampling 3 is the coarsest grid that resolves the speckle of the prototype's 6.5 um pixel
# (pitch / n <= lambda F# / 2 = 2.27 um); a coarser one is rendered with a warning.
render: {supersampling: 3, speckle: true, motion_samples: 2}
# overrides: {sensor.read_noise_e: 8}    # dotted scene keys on every sample
quick:                                   # --quick: the CI size (speckle not resolved: warned)
  render: {supersampling: 1, speckle: true, motion_samples: 2}
  motion: {probability: 0}
