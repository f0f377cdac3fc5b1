# Carbon-fibre composite, matte face: Lambertian, rho in the 0.2-0.8 range of PHYSICS.md
# (Materials table, "composite"); 0.35 is a mid-dark estimate.
name: composite
description: Carbon-fibre composite, matte face
model: lambertian
albedo: 0.35
