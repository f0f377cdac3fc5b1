# sltwin study sweep: one or more scene keys (dotted paths; camera-definition keys through
# rig.camera_overrides) over values or a range, crossed, each setting running another study.
# scene: ../plane_600mm.yaml       # base scene (default: the inner study's)
# seed: 1
study: precision                  # the study run at each setting
settings:                         # its own keys (as in scenes/studies/precision.yaml), quick: section included
  distances_m: [0.6, 1.0, 1.4]
  sun_distances_m: [1.3]
  repeats: 3
  quick: {distances_m: [0.6], sun_distances_m: [1.3], repeats: 2}
keys:                             # crossed: every combination
  - key: rig.camera_overrides.geometry.baseline_m
    label: baseline (m)
    values: [0.06, 0.08, 0.1, 0.125, 0.15]
    # range: {from: 0.06, to: 0.15, steps: 5, log: false}   # instead of values
metrics: [sigma_um_dark_at_0p6m, plane_rms_um_dark_at_0p6m]   # headline figures of the inner study, one plot each per key
quick:
  keys:
    - key: rig.camera_overrides.geometry.baseline_m
      label: baseline (m)
      values: [0.08, 0.12]
