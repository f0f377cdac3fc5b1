# Glossy white paint: Lambertian base rho 0.8 under a clear coat n 1.5, alpha 0.05-0.15
# (PHYSICS.md, Materials table).
name: glossy_white_paint
description: Glossy white paint (Lambertian base under a dielectric clear coat)
model: glossy_paint
albedo: 0.8
coat_ior: 1.5
coat_alpha: 0.1
