name: composite
description: Carbon-fibre composite, matte face
model: lambertian
albedo: 0.35
