name: white_panel
description: Matte white background panel
model: lambertian
albedo: 0.70
