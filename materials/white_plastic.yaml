name: white_plastic
description: White plastic or 3D print, matte
model: lambertian
albedo: 0.80
