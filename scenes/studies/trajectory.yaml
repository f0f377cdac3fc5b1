# sltwin study trajectory (paper Fig. 8, Sec. V.A): the defaults, spelled out. Every key is optional.
# scene: ../trajectory_cube.yaml   # base scene; its first object is the tracked one
# seed: 1
speeds_cm_s: [1, 3, 5, 7]          # the approach in equal-length segments, one speed each
start_position_m: [0.03, -0.02, 1.3]   # the cube in the device frame at the start ...
end_position_m: [-0.01, 0.01, 0.45]    # ... and at the end of the approach
capture_spacing_mm: 20             # one capture per 20 mm of travel
every_capture: false               # true (or --full): one capture per capture_interval_s instead
capture_interval_s: 0.5            # the 3D image period for every_capture
rest_distances_m: [0.5, 1.3]       # precision at rest
rest_captures: 5
time_offset_ms: 50                 # the robot's clock against the camera's (paper: < 100 ms)
timestamp_jitter_ms: 10            # robot timestamp error, standard deviation (paper: < 25 ms)
init_offset_mm: 3                  # ICP start: the truth moved by this much ...
init_offset_deg: 2                 # ... and turned by this much, in seeded directions
quick:                             # the --quick (CI) size
  capture_spacing_mm: 400
  rest_distances_m: [0.5]
  rest_captures: 2
