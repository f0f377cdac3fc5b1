# sltwin study precision (paper Fig. 3): the defaults, spelled out. Every key is optional.
# scene: ../plane_600mm.yaml       # base scene; its first object is the plane
# seed: 1
# overrides: {render.supersampling: 3, sensor.read_noise_e: 13}   # dotted scene keys
distances_m: [0.45, 0.5, 0.6, 0.7, 0.8, 1.0, 1.2, 1.5]        # dark series
sun_distances_m: [0.45, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0] # direct sunlight
repeats: 5                        # captures per distance (re-exposures of one render)
speckle: true
sun_spectrum: AM0                 # AM0 | AM1.5G
sun_direction_to_sun: [0.3, -0.4, -1.0]   # world frame: behind the camera, lighting the plane
sun_range_m: 2.1                  # far end of the widened working range (disparity window) in sunlight
roi_fraction: 0.8                 # central part of the image evaluated
good_fraction_of_distance: 0.01   # a pixel counts when within 1 % of distance of the truth
max_sigma_um_for_range: 1000      # max_range_m_sun: sigma <= this ...
min_coverage_for_range: 0.9       # ... and coverage >= this
quick:                            # the --quick (CI) size
  distances_m: [0.45, 0.6, 1.0]
  sun_distances_m: [0.6, 1.3]
  repeats: 3
