# sltwin study materials (paper Table II): the defaults, spelled out. Every key is optional.
# scene: ../plane_600mm.yaml       # base scene; its first object is the plane
# seed: 1
materials: [brushed_aluminium, white_plastic, grey_plastic, composite, white_panel, mli, polished_metal,
            glossy_white_paint, glossy_black_paint, solar_panel, osr, black_paint]
angles_deg: [0, 5, 10, 20, 30, 45, 60]   # surface normal from the device's z-axis (about the vertical)
distance_m: 0.6
speckle: true
roi_fraction: 0.8
good_fraction_of_distance: 0.01   # a pixel counts when within 1 % of distance of the truth
min_coverage_good: 0.8            # "good" at an angle
min_coverage_limited: 0.3         # "limited" when the best angle reaches this
quick:                            # the --quick (CI) size
  materials: [white_plastic, mli, osr]
  angles_deg: [0, 20]
