# MLI blanket, aluminised Kapton seen from the Kapton side (PHYSICS.md, Materials table): film
# n 1.70 (front reflection 6.7 % at normal incidence), aluminium n, k as for brushed aluminium
# (R 0.87 in air, 0.79 against the film), wrinkles with RMS slope 5-15 deg over mm to cm.
# metal_alpha: vapour-deposited metal is nearly specular (estimate).
name: mli
description: MLI, aluminised Kapton (smooth film over aluminium, wrinkled)
model: mli
film_ior: 1.70
metal_ior_n: 2.7
metal_ior_k: 8.2
metal_alpha: 0.03
wrinkle_slope_deg: 10
wrinkle_correlation_length_m: 0.005
