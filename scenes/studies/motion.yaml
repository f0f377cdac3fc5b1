# sltwin study motion (paper Fig. 4): the defaults, spelled out. Every key is optional.
# scene: ../plane_600mm.yaml       # base scene; its first object is the plane
# seed: 1
velocities_cm_s: [0, 2, 4, 6, 8]  # camera toward the plane, along its optical axis
captures_per_velocity: 3          # 3D images along each approach
start_distance_m: 0.6
capture_interval_s: 0.3           # capture k starts k x this into the approach
speckle: true                     # surface-attached speckle (docs/studies.md)
direction: axial                  # axial: toward the plane along the optical axis; lateral: along the baseline
roi_fraction: 0.8
quick:                            # the --quick (CI) size
  velocities_cm_s: [0, 8]
  captures_per_velocity: 1
