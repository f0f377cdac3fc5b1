name: black_paint
description: Black paint (Lambertian)
model: lambertian
albedo: 0.05
