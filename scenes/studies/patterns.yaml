# sltwin study patterns (paper Sec. III.A): the defaults, spelled out. Every key is optional.
# scene: ../plane_600mm.yaml       # base scene: its camera definition gives the projector and the working range
# seed: 1
frequencies: 5                    # K, the projector's highest included
phases: 3                         # equally spaced phases per frequency (paper: 0, 120, 240 deg)
min_cycles_per_px: 0.005          # lowest candidate frequency
grid_cycles_per_px: 0.0005        # candidate spacing (C(70, 4) = 916 895 sets for the prototype)
step_px: 0.25                     # sampling of the code's ZNCC
tie_tolerance: 0.02               # within this of the lowest side lobe, the highest RMS frequency wins
window_margin_px: 10              # added to the working range's disparity span
top: 10                           # best sets listed in the report
compare: true                     # run the precision study with each set
# naive_cycles_per_px: [...]      # default: the highest x (1, 7/8, 3/4, 5/8, 1/2)
precision:                        # the precision study's own keys, for the comparison
  distances_m: [0.5, 0.8, 1.2]
  sun_distances_m: [1.0]
  repeats: 3
  quick: {distances_m: [0.6, 1.2], sun_distances_m: [1.0], repeats: 3}
quick:
  grid_cycles_per_px: 0.001
