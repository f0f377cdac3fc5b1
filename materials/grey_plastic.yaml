name: grey_plastic
description: Grey plastic, matte
model: lambertian
albedo: 0.50
