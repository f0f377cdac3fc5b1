# Black paint, matte. rho 0.03-0.08 at 810 nm: PHYSICS.md, Materials table.
name: black_paint
description: Black paint (Lambertian)
model: lambertian
albedo: 0.05
