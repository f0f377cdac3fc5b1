# Matte white background panel: Lambertian, rho 0.2-0.8 at 810 nm (PHYSICS.md, Materials table).
name: white_panel
description: Matte white background panel
model: lambertian
albedo: 0.70
