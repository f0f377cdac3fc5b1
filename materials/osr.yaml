# Optical solar reflector: smooth fused silica (n 1.453 at 810 nm) over silver, about 0.95,
# a mirror (PHYSICS.md, Materials table). back_reflectance 0.95 gives R(0) = 0.950 in total.
name: osr
description: Optical solar reflector (fused silica second-surface silver mirror)
model: mirror
glass_ior: 1.453
back_reflectance: 0.95
