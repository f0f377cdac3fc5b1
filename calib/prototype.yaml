# sltwin camera definition "prototype": the compact interferometric active-stereo camera of
# Thielemann et al., "Compact high-resolution 3D real-time imaging for robotic vision with
# sub-mm accuracy" (SINTEF / Thales Alenia Space). Values marked (dagger) are not in the paper:
# they are chosen defaults (DESIGN.md, "Default camera").
name: prototype
image_size: [500, 500]            # paper: 2 x 500x500 px
lens:
  fov_deg: 15.0                   # paper: 15 x 15 deg -> f = 250 / tan(7.5 deg) = 1899 px
  f_number: 5.6                   # paper: f/5.6
  transmission: 0.9               # lens + 4 nm filter at 810 nm, filter peak T (dagger)
  telecentric: true               # paper: chief ray normal to the sensor across the sensor
filter:                           # 4 nm sunlight filter between lens and sensor (paper)
  centre_nm: 810.0                # paper: centred at the laser wavelength
  fwhm_nm: 4.0                    # paper: 4 nm pass width
  n_eff: 2.0                      # gives -4.8 nm at 12.6 deg (PHYSICS.md) (dagger)
  peak_transmission: 0.9          # (dagger)
  shape: butterworth              # maximally flat multi-cavity curve (dagger)
  order: 4                        # 4 cavities (dagger)
  blocking_od: 4.0                # OD4 out of band (dagger)
laser:
  wavelength_drift_nm: 0.0        # paper: TEC-stabilised
  coherence_length_m: 10.0        # single-frequency diode, about 10 MHz linewidth (dagger)
cameras:
  # Small differences between the two units (dagger), so nothing depends on a perfect pair.
  left:
    focal_scale: 1.0
    principal_offset_px: [0.8, -0.6]
    distortion: [-0.08, 0.05, 0.0002, -0.0001, 0.0]   # k1 k2 p1 p2 k3, mild (dagger)
  right:
    focal_scale: 1.0012
    principal_offset_px: [-1.1, 0.9]
    distortion: [-0.075, 0.04, -0.0001, 0.0002, 0.0]
geometry:
  baseline_m: 0.100               # (dagger)
  convergence_m: 0.8              # axes cross at 0.8 m on the bisector (dagger)
  right_rotation_error_mrad: [0.3, -0.2, 0.4]  # mounting error of the right camera (dagger)
sensor:
  # Twin calibration (dagger): the pixel pitch sets the photons per pixel (and the speckle
  # averaging), so it is the value chosen to reproduce the paper's dark precision at 0.6 m,
  # "< 100 um" (Fig. 3) and "0.1 mm" (Table III). `study sweep` over sensor.pitch_um with the
  # precision study (5 repeats at 0.6 m): 5.5 um -> 115 um, 6.0 -> 102.5, 6.5 -> 91.8,
  # 7.0 -> 83.6, 7.4 -> 78.6 um. 6.5 um meets the bound with 8 % to spare; the other paper
  # figures are predicted with it, untuned (results/fidelity/, docs/fidelity.md).
  pitch_um: 6.5
  qe: 0.30                        # at 810 nm (dagger)
  full_well_e: 13500              # (dagger)
  read_noise_e: 13                # (dagger)
  dark_current_e_per_s: 125       # (dagger)
  gain_dn_per_e: 0.30             # 13.5 ke- -> 4050 DN + black level (dagger)
  black_level_dn: 32              # (dagger)
  bit_depth: 12
  max_exposure_s: 0.028           # paper: 150-450 ms per 15-pair capture
  autoexposure_fraction: 0.9      # brightest 0.1 % of pixels below 90 % of full scale
  autoexposure_percentile: 99.9
  prnu_percent: 0.0               # fixed-pattern gain noise, off by default (dagger)
  dsnu_e: 0.0                     # fixed-pattern dark offset, off by default (dagger)
projector:
  wavelength_nm: 810              # paper
  power_w: 0.8                    # paper: 800 mW optical
  efficiency: 0.5                 # half lost in the Michelson return port (dagger)
  beam_half_angle_deg: 10.0       # Gaussian envelope covering the 15 deg field (dagger)
  visibility: 1.0
  separation_per_tilt_mm: 10.333  # 6 mrad -> 62 um source separation -> ~20 fringes (paper)
  max_tilt_mrad: 6.0              # paper: maximum mirror tilt
  # Default pattern set: 5 frequencies x 3 phases {0, 120, 240} deg = 15 frames.
  # Tilts 6.0, 4.875, 2.25, 1.875, 1.5 mrad, i.e. about 20, 16.25, 7.5, 6.25 and 5 fringes over
  # the 500 px image (0.040, 0.0325, 0.015, 0.0125, 0.010 cycles/px). The highest is the
  # projector's maximum (paper, III.A rule 1). The others were chosen by exhaustive search on a
  # 0.0005 cycles/px grid for the lowest ZNCC side lobe over a 330 px disparity window, keeping
  # the RMS frequency high (side lobe 0.35, RMS frequency 0.025 cycles/px). A test checks the
  # code is unique over the disparity window of the working range.
  patterns: prototype_patterns.json
working_range_m: [0.45, 1.5]      # paper: 0.5-1.5 m; DESIGN.md default 0.45-1.5 m
