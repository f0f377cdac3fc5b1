# Grey plastic: Lambertian, rho 0.2-0.8 at 810 nm (PHYSICS.md, Materials table).
name: grey_plastic
description: Grey plastic, matte
model: lambertian
albedo: 0.50
