# Polished aluminium: GGX conductor, alpha 0.01-0.03 (PHYSICS.md, Materials table); n, k of
# aluminium at 810 nm as for brushed aluminium (R(0) = 0.87).
name: polished_metal
description: Polished aluminium (isotropic GGX conductor)
model: conductor
alpha: 0.02
ior_n: 2.7
ior_k: 8.2
