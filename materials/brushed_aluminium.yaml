# Lightly brushed aluminium. Roughness and diffuse lobe from Ward 1992, "Measuring and modeling
# anisotropic reflection", SIGGRAPH (measured fit: alpha_x 0.088, alpha_y 0.13, rho_d 0.15);
# n, k of aluminium at 810 nm from PHYSICS.md (Materials table; R(0) = 0.87).
# alpha_x is along the frame tangent t (set t to the brushing direction).
name: brushed_aluminium
description: Lightly brushed aluminium (anisotropic GGX conductor plus a diffuse lobe)
model: conductor
alpha_x: 0.09
alpha_y: 0.13
ior_n: 2.7
ior_k: 8.2
diffuse_albedo: 0.15
