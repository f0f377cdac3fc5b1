# White plastic or 3D print: Lambertian, rho 0.8 at 810 nm (PHYSICS.md, Materials table).
name: white_plastic
description: White plastic or 3D print, matte
model: lambertian
albedo: 0.80
