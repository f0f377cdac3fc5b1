# Space solar panel: AR-coated cover glass (1-4 % specular) over GaAs, which absorbs at 810 nm
# (diffuse about 0.05) (PHYSICS.md, Materials table). Silver grid: 20 um lines at 0.5 mm pitch
# (4 % cover, the usual 3-5 % grid shadowing of space cells) with diffuse reflectance 0.8; these
# grid numbers are estimates, not measurements.
name: solar_panel
description: Solar panel, AR cover glass over GaAs cells with silver grid lines
model: solar_panel
glass_reflectance: 0.02
cell_albedo: 0.05
grid_pitch_m: 0.0005
grid_width_m: 0.00002
grid_albedo: 0.8
